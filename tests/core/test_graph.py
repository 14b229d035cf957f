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
