"""The dense packer's numba kernels against their NumPy twins (``naive.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from porosim_dense import _driver as D
from porosim_dense import _kernels as K

from . import naive


NO_PLANES = (np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))


def random_state(seed, n, per, phi=0.5, spread=0.3):
    rng = np.random.default_rng(seed)
    r = 0.5 * (1 + spread * (rng.random(n) - 0.5))
    V = 4 / 3 * np.pi * np.sum(r**3)
    L = np.full(3, (V / phi) ** (1 / 3))
    L[2] *= 1.3
    x = rng.random((n, 3)) * L
    return x, r, L, np.array(per, dtype=np.bool_)


def build(x, r, L, per, skin, quantile=1.0):
    h = 2 * np.quantile(r, quantile) + skin     # below 1: the larger spheres are 'big'
    ncell = np.maximum(1, np.floor(L / h)).astype(np.int64)
    nbr = np.empty(64 * len(r) + 16, np.int64)
    start, m = K.verlet_build(x, r, L, per, ncell, L / ncell, skin, nbr)
    assert m >= 0
    return start, nbr[:m]


@given(seed=st.integers(0, 10_000), n=st.integers(2, 35),
       per=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       skin=st.floats(0.0, 0.5), ordered=st.booleans(),
       quantile=st.sampled_from([1.0, 0.9, 0.3]), spread=st.sampled_from([0.3, 1.6]))
def test_verlet_list_is_every_close_pair(seed, n, per, skin, ordered, quantile, spread):
    x, r, L, per = random_state(seed, n, per, spread=spread)
    if ordered:                 # centres in cell order, as the driver keeps them
        h = 2 * np.quantile(r, quantile) + skin
        ncell = np.maximum(1, np.floor(L / h)).astype(np.int64)
        _, order = K.cell_sort(x, ncell, L / ncell)
        x, r = K.gather_rows(x, order), r[order]
        assert np.array_equal(K.cell_sort(x, ncell, L / ncell)[1], np.arange(n))
    start, nbr = build(x, r, L, per, skin, quantile)
    listed = [(i, int(j)) for i in range(n) for j in nbr[start[i]:start[i + 1]]]
    got = {(min(i, j), max(i, j)) for i, j in listed}
    assert all(i != j for i, j in listed)
    assert len(got) == len(listed)           # no pair twice
    assert got == naive.pairs_within(x, r, L, per, skin)


@given(seed=st.integers(0, 10_000), n=st.integers(2, 50),
       per=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       phi=st.floats(0.2, 0.9))
def test_forces_match_all_pairs(seed, n, per, phi):
    x, r, L, per = random_state(seed, n, per, phi=phi)
    wall = ~per
    start, nbr = build(x, r, L, per, 0.1)
    F = np.zeros((n, 3))
    stats = np.zeros(6)
    v = np.random.default_rng(seed).normal(size=(n, 3))
    K.forces(x, v, r, start, nbr, K.Cell(L, per, wall), K.Planes(*NO_PLANES), F, stats)
    F2, U2, worst2, nc2 = naive.forces(x, r, L, per, wall)
    np.testing.assert_allclose(F, F2, rtol=1e-10, atol=1e-12)
    assert stats[0] == pytest.approx(U2, rel=1e-10, abs=1e-14)
    assert stats[1] == pytest.approx(worst2, rel=1e-10, abs=1e-14)
    assert stats[3] == nc2
    assert stats[4] == pytest.approx(np.sum(F2 * F2), rel=1e-9, abs=1e-14)
    assert stats[5] == pytest.approx(np.sum(F2 * v), rel=1e-9, abs=1e-12)


@given(seed=st.integers(0, 10_000), n=st.integers(1, 30))
def test_plane_boundary_matches_twin(seed, n):
    """Tangent planes of a generic boundary: linear signed distance, harmonic overlap."""
    x, r, L, per = random_state(seed, n, (False, True, False), phi=0.05)
    rng = np.random.default_rng(seed)
    k = rng.integers(0, n + 1)
    bidx = np.sort(rng.choice(n, size=k, replace=False)).astype(np.int64)
    bn = rng.normal(size=(k, 3))
    bn /= np.linalg.norm(bn, axis=1)[:, None]
    bx0 = x[bidx] + 0.05 * rng.normal(size=(k, 3))
    bg0 = -r[bidx] + 0.2 * rng.normal(size=k)
    start, nbr = np.zeros(n + 1, np.int64), np.zeros(0, np.int64)      # no pairs
    F = np.zeros((n, 3))
    stats = np.zeros(6)
    v = rng.normal(size=(n, 3))
    K.forces(x, v, r, start, nbr, K.Cell(L, per, np.zeros(3, bool)),
             K.Planes(bidx, bg0, bn, bx0), F, stats)
    F2, U2, worst2, nc2 = naive.plane_forces(x, r, bidx, bg0, bn, bx0)
    np.testing.assert_allclose(F, F2, rtol=1e-12, atol=1e-14)
    assert stats[0] == pytest.approx(U2, abs=1e-14) and stats[3] == nc2
    assert stats[1] == pytest.approx(worst2, abs=1e-14)
    assert stats[4] == pytest.approx(np.sum(F2 * F2), abs=1e-12)
    assert stats[5] == pytest.approx(np.sum(F2 * v), abs=1e-12)


def test_forces_are_minus_the_energy_gradient():
    x, r, L, per = random_state(3, 20, (True, False, True), phi=0.7)
    wall = ~per
    _, U0, _, _ = naive.forces(x, r, L, per, wall)
    F, _, _, _ = naive.forces(x, r, L, per, wall)
    h = 1e-6
    for i, a in [(0, 0), (5, 1), (11, 2)]:
        xp, xm = x.copy(), x.copy()
        xp[i, a] += h
        xm[i, a] -= h
        g = (naive.forces(xp, r, L, per, wall)[1] - naive.forces(xm, r, L, per, wall)[1]) / (2 * h)
        assert F[i, a] == pytest.approx(-g, rel=1e-5, abs=1e-9)


@given(seed=st.integers(0, 10_000), dt=st.floats(0.01, 0.5), alpha=st.floats(0.0, 0.2),
       n_pos=st.integers(0, 10), sign=st.sampled_from([1.0, -1.0]))
def test_fire_step_matches_twin(seed, dt, alpha, n_pos, sign):
    rng = np.random.default_rng(seed)
    n = 7
    x, v, F = rng.normal(size=(3, n, 3))
    F = sign * np.abs(F) * np.sign(v)         # power of either sign
    inv_m = 1 / (1 + rng.random(n))
    fire = np.array([dt, alpha])
    fire_n = np.array([n_pos], np.int64)
    xk, vk = x.copy(), v.copy()
    K.fire_step(xk, vk, F, inv_m, fire, fire_n, 0.6)
    x2, v2, dt2, a2, n2 = naive.fire_step(x, v, F, inv_m, dt, alpha, n_pos, 0.6)
    np.testing.assert_allclose(xk, x2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vk, v2, rtol=1e-12, atol=1e-12)
    assert fire[0] == pytest.approx(dt2) and fire[1] == pytest.approx(a2)
    assert fire_n[0] == n2


def test_cell_sort_is_a_partition():
    x, r, L, per = random_state(1, 500, (True, True, False))
    ncell = np.array([3, 4, 2])
    start, order = K.cell_sort(x, ncell, L / ncell)
    assert sorted(order.tolist()) == list(range(500))
    c = np.minimum((x / (L / ncell)).astype(int), ncell - 1)
    flat = c[:, 0] + 3 * (c[:, 1] + 4 * c[:, 2])
    for k in range(24):
        assert set(order[start[k]:start[k + 1]].tolist()) == set(np.flatnonzero(flat == k))


def test_minimise_removes_overlaps_below_jamming():
    """The engine relaxes a random dense start free of overlaps (no list left stale)."""
    x, r, L, per = random_state(5, 300, (True, True, True), phi=0.55)
    eng = D.Engine(x, r, L, per, (False,) * 3)
    st_ = eng.minimise(1.0, 1e-7, 50_000)
    assert st_.status == K.CONVERGED
    F2, U2, worst2, _ = naive.forces(eng.x, eng.r, L, per, np.zeros(3, bool))
    assert worst2 < 1e-7
