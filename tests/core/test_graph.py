"""The bulk-built contact graph equals the one networkx builds edge by edge."""

import gc

import networkx as nx
import numpy as np
from hypothesis import given, strategies as st

from porosim.graph import contact_graph
from porosim.testing import packings


def edge_by_edge(p, tolerance):
    i, j, gap = p.contact_pairs(tolerance)
    g = nx.Graph()
    g.add_nodes_from((k, {"radius": r}) for k, r in enumerate(p.radii.tolist()))
    g.add_edges_from((a, b, {"gap": d}) for a, b, d in zip(i.tolist(), j.tolist(), gap.tolist()))
    return g


@given(packings(), st.floats(0.0, 0.5))
def test_bulk_graph_equals_networkx_built(p, relative_tolerance):
    tolerance = relative_tolerance * float(np.mean(p.radii)) if len(p) else 0.0
    fast, slow = p.contacts(tolerance), edge_by_edge(p, tolerance)
    assert nx.utils.graphs_equal(fast, slow)  # nodes, edges and every attribute
    assert sorted(fast.edges(data="gap")) == sorted(slow.edges(data="gap"))
    assert fast.number_of_edges() == len(p.contact_pairs(tolerance)[0])


def test_graph_is_mutable_like_any_networkx_graph_and_collector_restored():
    i, j, gap = np.array([0, 0, 1]), np.array([1, 2, 2]), np.array([0.1, 0.2, 0.3])
    assert gc.isenabled()
    g = contact_graph(np.array([1.0, 2.0, 3.0, 4.0]), i, j, gap)
    assert gc.isenabled()
    assert g.degree(3) == 0 and g[2][0]["gap"] == 0.2 and g[0][2] is g[2][0]
    g.add_edge(3, 0, gap=0.5)
    g.remove_edge(0, 1)
    assert sorted(g.edges(data="gap")) == [(0, 2, 0.2), (0, 3, 0.5), (1, 2, 0.3)]
    assert dict(g.nodes(data="radius")) == {0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0}


def lattice(m=6, radius=0.499):
    """m^3 spheres on a simple cubic lattice of unit spacing in a periodic cube: 3 m^3 contacts."""
    import porosim
    g = (np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5)
    cell = porosim.domain("box", lengths=(m,) * 3, periodic=(True,) * 3)
    return porosim.Packing(positions=g, radii=np.full(len(g), radius), domain=cell)


def test_lazy_graph_is_an_ordinary_networkx_graph():
    import copy
    import pickle
    p = lattice()
    g, ref = p.contacts(0.01), edge_by_edge(p, 0.01)
    assert isinstance(g, nx.Graph) and len(g) == 216 and g.number_of_edges() == 648
    assert len(g._adj._made) == 0            # nothing built yet
    assert g[0][1] is g[1][0]                 # one attribute dict per edge, seen from both ends
    g[0][1]["gap"] = 7.0                      # attribute updates show from both ends
    assert g.edges[1, 0]["gap"] == 7.0
    g[0][1]["gap"] = ref[0][1]["gap"]
    assert np.int64(3) in g and 3.0 in g and "3" not in g and -1 not in g and 216 not in g
    assert g.nodes[np.int64(5)] == {"radius": 0.499}
    assert nx.utils.graphs_equal(g, ref)
    for h in (g.copy(), copy.deepcopy(g), pickle.loads(pickle.dumps(g)), nx.Graph(g)):
        assert nx.utils.graphs_equal(h, ref)
    assert nx.number_connected_components(g) == 1
    assert nx.shortest_path_length(g, 0, 215) == nx.shortest_path_length(ref, 0, 215)
    assert sorted(g.subgraph(range(10)).edges) == sorted(ref.subgraph(range(10)).edges)
    assert g.to_directed().number_of_edges() == 2 * 648
    assert dict(g.degree) == dict(ref.degree)
    assert nx.to_scipy_sparse_array(g, weight="gap").sum() == nx.to_scipy_sparse_array(ref, weight="gap").sum()


def test_lazy_graph_stays_consistent_through_changes_after_partial_reads():
    p = lattice()
    g, ref = p.contacts(0.01), edge_by_edge(p, 0.01)
    _ = g[0], g.nodes[0]                      # some rows built, the rest not
    for h in (g, ref):
        h.remove_edge(0, 1)
        h.add_edge(0, 100, gap=1.0)
        h.remove_node(5)
        h.add_node("extra", radius=2.0)
    assert nx.utils.graphs_equal(g, ref)
    assert 1 not in g[0] and 0 not in g[1] and g[100][0]["gap"] == 1.0
    assert g.number_of_edges() == ref.number_of_edges()
    g.clear_edges()
    assert g.number_of_edges() == 0 and len(g) == 216


def test_a_traversal_builds_the_rest_in_bulk_with_the_same_dicts():
    p = lattice(12)                           # 1728 nodes: bulk after 1024 single rows
    g, ref = p.contacts(0.01), edge_by_edge(p, 0.01)
    first = g._adj[0]
    seen = [g._adj[k] for k in range(1100)]
    assert not g._adj._lazy and g._adj[0] is first and seen[7] is g._adj[7]
    assert g[0][1] is g[1][0]
    assert nx.utils.graphs_equal(g, ref)


def test_empty_and_missing():
    import porosim
    box = porosim.domain("box", lengths=(1.0, 1.0, 1.0))
    g = porosim.Packing(positions=np.zeros((0, 3)), radii=np.zeros(0), domain=box).contacts(0.0)
    assert len(g) == 0 and g.number_of_edges() == 0 and list(g.edges) == []
    g = contact_graph(np.ones(3), np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    assert g.number_of_edges() == 0 and list(g[2]) == [] and 3 not in g
    try:
        g[3]
    except KeyError:
        pass
    else:  # pragma: no cover
        raise AssertionError("g[3] should raise KeyError")
