"""The contact graph as a :class:`networkx.Graph`, built in bulk from pair arrays.

``Graph.add_edges_from`` costs a Python call and an attribute merge per edge, and millions of
new attribute dicts set off the cyclic garbage collector again and again (it rescans every
live container each time). Here the adjacency is assembled per node from sorted arrays with
the collector paused; the result is an ordinary ``networkx.Graph``, identical to one built
edge by edge. For beds beyond about 10^6 spheres prefer :meth:`Packing.contact_pairs`, the
arrays themselves.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager

import networkx as nx
import numpy as np


@contextmanager
def _collector_paused():
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def contact_graph(radii: np.ndarray, i: np.ndarray, j: np.ndarray, gap: np.ndarray) -> nx.Graph:
    """Graph on nodes ``0 .. len(radii)-1`` (attribute ``radius``, m) with edges ``(i, j)``
    (attribute ``gap``, m); each unordered pair must appear once."""
    n, m = len(radii), len(i)
    with _collector_paused():
        edge_data = [{"gap": g} for g in np.asarray(gap, dtype=float).tolist()]
        source = np.concatenate([i, j]).astype(np.int64, copy=False)
        order = np.argsort(source, kind="stable")
        target = np.concatenate([j, i])[order].tolist()
        data = [edge_data[k] for k in (order % m if m else order).tolist()]
        ends = np.cumsum(np.bincount(source, minlength=n)).tolist()
        adjacency, start = {}, 0
        for node, end in enumerate(ends):
            adjacency[node] = dict(zip(target[start:end], data[start:end]))
            start = end
        g = nx.Graph()
        g._node.update((k, {"radius": r}) for k, r in enumerate(np.asarray(radii).tolist()))
        g._adj.update(adjacency)
    return g
