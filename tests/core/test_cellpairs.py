"""The numba cell-list pair search gives exactly the k-d tree's pairs and gaps."""

import numpy as np
from hypothesis import given, settings, strategies as st

import porosim
from porosim.cellpairs import cell_pairs
from porosim.neighbors import close_pairs


@st.composite
def beds(draw):
    lengths = draw(st.tuples(*[st.floats(0.5, 2.0)] * 3))
    periodic = draw(st.tuples(*[st.booleans()] * 3))
    n = draw(st.integers(2, 400))
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n, 3)) * lengths
    if draw(st.booleans()):                  # lattice-like: many gaps near the tolerance
        x = np.round(x * 10) / 10
    r = rng.uniform(0.005, draw(st.floats(0.01, 0.08)), n)
    tol = draw(st.floats(-0.02, 0.05))
    return x, r, np.zeros(3), np.array(lengths), periodic, tol


@given(beds())
@settings(max_examples=60, deadline=None)
def test_cell_pairs_equal_kd_tree_pairs(bed):
    x, r, lo, hi, periodic, tol = bed
    got = cell_pairs(x, r, lo, hi, periodic, tol)
    want = close_pairs(x, r, lo, hi, periodic, tol)
    if got is None:                          # too few cells across a periodic axis, or no reach
        reach = 2 * r.max() + tol
        assert reach <= 0 or any(p and np.floor((hi - lo)[a] / reach) < 3
                                 for a, p in enumerate(periodic))
        return
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_contact_pairs_takes_the_cell_list_on_large_beds(monkeypatch):
    import porosim.cellpairs as cp
    m = 30                                  # 27 000 spheres, above MIN_SPHERES
    g = (np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5)
    cell = porosim.domain("box", lengths=(m,) * 3, periodic=(True,) * 3)
    p = porosim.Packing(positions=g, radii=np.full(len(g), 0.499), domain=cell)
    assert len(p) >= cp.MIN_SPHERES
    calls = []
    real = cp.cell_pairs
    monkeypatch.setattr(cp, "cell_pairs", lambda *a: calls.append(1) or real(*a))
    i, j, gap = p.contact_pairs(0.01)
    assert calls and len(i) == 3 * m ** 3
    lo, hi = cell.bounds
    for a, b in zip((i, j, gap), close_pairs(p.positions, p.radii, lo, hi, cell.periodic, 0.01)):
        np.testing.assert_array_equal(a, b)
