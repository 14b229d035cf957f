"""The contact graph: a :class:`networkx.Graph` whose dicts are built when first read.

A graph of 10^6 spheres and 3 x 10^6 contacts built the usual way holds 4 x 10^6 Python
dicts (one per node, one per edge's attributes, one per node's neighbours): about 6 s and
1 GB, most of it for nodes and edges a user never looks at. :class:`ContactGraph` keeps the
pair arrays (sorted into a CSR of both directions) and makes a node's neighbour dict, and
the attribute dicts of its edges, on first access: ``contacts()`` costs the pair search and
a sort, and a traversal pays for what it visits. Every networkx algorithm, view and copy
works on it unchanged (they read ``G._adj`` and ``G._node`` as mappings); an edge's
attribute dict is one object seen from both ends, as in networkx. The first structural
change (adding or removing nodes or edges) builds every dict, after which the graph is an
ordinary networkx graph. For beds far beyond 10^6 spheres, or for vectorised work, prefer
the arrays themselves: :meth:`porosim.Packing.contact_pairs`.
"""

from __future__ import annotations

import gc
from collections.abc import MutableMapping
from contextlib import contextmanager

import networkx as nx
import numpy as np

__all__ = ["ContactGraph", "contact_graph"]


@contextmanager
def _collector_paused():
    """Millions of new dicts would set off the cyclic collector again and again."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _index(u, n: int):
    """The sphere index 0 <= k < n that the key ``u`` equals (as a dict would match it), or None."""
    try:
        k = int(u)
    except (TypeError, ValueError, OverflowError):
        return None
    try:
        same = bool(k == u)
    except Exception:  # noqa: BLE001 - an odd key that cannot compare: not a sphere index
        return None
    return k if same and 0 <= k < n else None


class _Lazy(MutableMapping):
    """A dict of keys 0..n-1 whose values are made on first access by ``self._make(k)``.

    Any assignment or deletion first makes every value (:meth:`materialize`), and so does
    reading more than 1/64 of them one by one (a traversal); from then on it is a plain
    dict in the same key order."""

    def __init__(self, n: int = 0):
        self._n = n
        self._made: dict = {}
        self._lazy = n > 0
        self._bulk = max(1024, n // 64)  # values made one by one before the rest in bulk

    def _make(self, k):  # pragma: no cover - abstract
        raise NotImplementedError

    def materialize(self) -> None:
        if self._lazy:
            made, make = self._made, self._make
            with _collector_paused():
                self._made = {k: made[k] if k in made else make(k) for k in range(self._n)}
            self._lazy = False

    def __getitem__(self, u):
        try:
            return self._made[u]
        except KeyError:
            pass
        k = _index(u, self._n) if self._lazy else None
        if k is None:
            raise KeyError(u)
        if len(self._made) >= self._bulk:  # a traversal: build the rest at once (faster)
            self.materialize()
            return self._made[k]
        value = self._made[k] = self._make(k)
        return value

    def __contains__(self, u):
        if self._lazy:
            return _index(u, self._n) is not None
        return u in self._made

    def __iter__(self):
        return iter(range(self._n)) if self._lazy else iter(self._made)

    def __len__(self):
        return self._n if self._lazy else len(self._made)

    def __setitem__(self, u, value):
        self.materialize()
        self._made[u] = value

    def __delitem__(self, u):
        self.materialize()
        del self._made[u]

    def clear(self):
        self._made = {}
        self._lazy = False

    def __repr__(self):
        return f"{type(self).__name__}({len(self)} keys, {len(self._made)} built)"


class _Nodes(_Lazy):
    """Node attribute dicts ``{"radius": r}`` (m), made on first access."""

    def __init__(self, radii=None):
        radii = np.zeros(0) if radii is None else np.asarray(radii, dtype=float)
        super().__init__(len(radii))
        self._radii = radii

    def _make(self, k):
        return {"radius": float(self._radii[k])}


class _Adjacency(_Lazy):
    """Neighbour dicts ``{j: edge_data}`` of each node, made on first access from the CSR of
    both directions; ``edge_data`` ``{"gap": g}`` (m) is one dict per edge, shared by both ends."""

    def __init__(self, n: int = 0, indptr=None, target=None, edge=None, gap=None):
        super().__init__(n)
        self._indptr, self._target, self._edge, self._gap = indptr, target, edge, gap
        self._data = [None] * (0 if gap is None else len(gap))

    def _make(self, k):
        a, b = int(self._indptr[k]), int(self._indptr[k + 1])
        data, gap, row = self._data, self._gap, {}
        for v, e in zip(self._target[a:b].tolist(), self._edge[a:b].tolist()):
            d = data[e]
            if d is None:
                d = data[e] = {"gap": float(gap[e])}
            row[v] = d
        return row

    def materialize(self) -> None:
        if self._lazy and self._indptr is not None:
            with _collector_paused():  # in bulk: lists once, then every row from list slices
                data, made = self._data, self._made
                gap = self._gap.tolist()
                if not made:
                    data[:] = [{"gap": g} for g in gap]
                else:
                    data[:] = [{"gap": g} if d is None else d for d, g in zip(data, gap)]
                seen = [data[e] for e in self._edge.tolist()]
                target, ends = self._target.tolist(), self._indptr.tolist()
                rows = {}
                for k in range(self._n):
                    rows[k] = made[k] if k in made else dict(zip(target[ends[k]:ends[k + 1]],
                                                                  seen[ends[k]:ends[k + 1]]))
                self._made = rows
        self._indptr = self._target = self._edge = self._gap = None
        self._data = []
        self._lazy = False


class ContactGraph(nx.Graph):
    """A :class:`networkx.Graph` of spheres (node attribute ``radius``, m) and contacts (edge
    attribute ``gap``, m) whose dicts are made when first read (see :mod:`porosim.graph`).

    It is a ``networkx.Graph`` in every respect: views, algorithms, ``copy()``, pickling and
    attribute updates work as usual. Adding or removing nodes or edges first builds the whole
    graph, so a changed graph is an ordinary one.
    """

    node_dict_factory = _Nodes
    adjlist_outer_dict_factory = _Adjacency

    def _materialize(self) -> None:
        for mapping in (self._node, self._adj):
            if isinstance(mapping, _Lazy):
                mapping.materialize()

    def number_of_edges(self, u=None, v=None):
        adj = self._adj
        if u is None and isinstance(adj, _Adjacency) and adj._lazy:
            return len(adj._data)
        return super().number_of_edges(u, v)

    # every structural change starts from the built graph
    def add_node(self, node_for_adding, **attr):
        self._materialize()
        super().add_node(node_for_adding, **attr)

    def add_nodes_from(self, nodes_for_adding, **attr):
        self._materialize()
        super().add_nodes_from(nodes_for_adding, **attr)

    def remove_node(self, n):
        self._materialize()
        super().remove_node(n)

    def remove_nodes_from(self, nodes):
        self._materialize()
        super().remove_nodes_from(nodes)

    def add_edge(self, u_of_edge, v_of_edge, **attr):
        self._materialize()
        super().add_edge(u_of_edge, v_of_edge, **attr)

    def add_edges_from(self, ebunch_to_add, **attr):
        self._materialize()
        super().add_edges_from(ebunch_to_add, **attr)

    def remove_edge(self, u, v):
        self._materialize()
        super().remove_edge(u, v)

    def remove_edges_from(self, ebunch):
        self._materialize()
        super().remove_edges_from(ebunch)

    def clear(self):
        self._materialize()
        super().clear()

    def clear_edges(self):
        self._materialize()
        super().clear_edges()


def contact_graph(radii: np.ndarray, i: np.ndarray, j: np.ndarray, gap: np.ndarray) -> ContactGraph:
    """Graph on nodes ``0 .. len(radii)-1`` (attribute ``radius``, m) with edges ``(i, j)``
    (attribute ``gap``, m); each unordered pair must appear once. The neighbours of a node
    come in the order: larger indices ascending, then smaller ones ascending (for pairs
    sorted by (i, j))."""
    radii = np.asarray(radii, dtype=float)
    n, m = len(radii), len(i)
    g = ContactGraph()
    g._node = _Nodes(radii)
    if m == 0:
        g._adj = _Adjacency(n, np.zeros(n + 1, np.int64), np.zeros(0, np.int64),
                            np.zeros(0, np.int64), np.zeros(0))
        return g
    source = np.concatenate([i, j]).astype(np.int64, copy=False)
    order = np.argsort(source, kind="stable")
    target = np.concatenate([j, i]).astype(np.int64, copy=False)[order]
    edge = order % m
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(source, minlength=n), out=indptr[1:])
    g._adj = _Adjacency(n, indptr, target, edge, np.asarray(gap, dtype=float))
    return g
