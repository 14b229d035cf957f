"""Numba kernels of porosim-thermal against slow, obviously-correct numpy twins."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from porosim_thermal import _kernels as K
from porosim_thermal.assembly import Network, explicit_limits, laplacian
from porosim_thermal.integrate import Physics, integrate, time_grid
from porosim_thermal.path import LaserPath, exposure_intervals, raster
from porosim_thermal.source import Source, beam_source, visible_from_above


def random_network(rng, n, conduct=(1e-9, 1e-3), rmin=1e-6, rmax=50e-6, kb=1e-6, fixed=False):
    r = np.exp(rng.uniform(np.log(rmin), np.log(rmax), n))
    C = 4 / 3 * np.pi * r ** 3 * 8000 * 500
    # a random tree (connected) plus extra edges
    i = list(range(1, n))
    j = [int(rng.integers(0, k)) for k in range(1, n)]
    for _ in range(n):
        a, b = rng.integers(0, n, 2)
        if a != b and (a, b) not in zip(i, j) and (b, a) not in zip(i, j):
            i.append(int(a))
            j.append(int(b))
    k = np.exp(rng.uniform(np.log(conduct[0]), np.log(conduct[1]), len(i)))
    free = np.ones(n, bool)
    if fixed and n > 2:
        free[rng.integers(0, n)] = False
    return Network(C, kb, i, j, k, free, 300.0), r


def explicit_step_twin(net, T, h):
    """One forward-Euler step with dense numpy: T + h C^-1 (-A T + kb T_R) on free spheres."""
    A = net.matrix().toarray()
    q = -A @ T + net.kb * net.T_R
    out = T + h * q / net.C
    out[~net.free] = T[~net.free]
    return out


@given(seed=st.integers(0, 2 ** 31), n=st.integers(2, 25))
@settings(max_examples=25)
def test_explicit_kernel_matches_dense_twin(seed, n):
    rng = np.random.default_rng(seed)
    net, _ = random_network(rng, n, fixed=True)
    T0 = rng.uniform(300, 2000, n)
    stab, mono, _ = net.explicit_limits()
    h = 0.5 * mono
    r = integrate(net, Source.none(n), Physics(), T0, duration=3 * h, dt=h, integrator="explicit",
                  output_times=[3 * h])
    T = T0.copy()
    for _ in range(3):
        T = explicit_step_twin(net, T, h)
    np.testing.assert_allclose(r.final, T, rtol=1e-11, atol=1e-9)


def test_laplacian_and_limits_twin():
    rng = np.random.default_rng(3)
    net, _ = random_network(rng, 30)
    A = net.matrix().toarray()
    assert np.allclose(A, A.T)
    assert np.allclose((A - np.diag(net.kb)).sum(axis=1), 0, atol=1e-15)
    lam = np.linalg.eigvals(np.diag(1 / net.C) @ A).real.max()
    stab, mono, _ = explicit_limits(net.matrix(), net.C)
    assert stab == pytest.approx(2 / lam, rel=1e-4)
    assert mono == pytest.approx(np.min(net.C / np.diag(A)))
    assert mono <= stab
    L = laplacian(3, [0, 1], [1, 2], [2.0, 3.0]).toarray()
    assert np.array_equal(L, [[2, -2, 0], [-2, 5, -3], [0, -3, 3]])


def test_explicit_limits_large_bed_uses_lanczos():
    rng = np.random.default_rng(4)
    net, _ = random_network(rng, 600, conduct=(1e-5, 1e-4), rmin=5e-6, rmax=25e-6)
    stab, mono, _ = net.explicit_limits()
    A = net.matrix().toarray()
    lam = np.linalg.eigvalsh(np.diag(net.C ** -0.5) @ A @ np.diag(net.C ** -0.5))[-1]
    assert stab == pytest.approx(2 / lam, rel=1e-3)
    assert stab <= 2 / lam  # conservative


@given(Ts=st.floats(50, 9000), C=st.floats(1e-12, 1e-5), h=st.floats(1e-9, 1e-2),
       hr=st.floats(1e-20, 1e-8))
def test_radiation_newton_matches_brentq(Ts, C, h, hr):
    T_R = 300.0
    x = K._radiate(Ts, C, h, hr, T_R)
    f = lambda y: C * (y - Ts) + h * hr * (y ** 4 - T_R ** 4)
    ref = brentq(f, min(Ts, T_R), max(Ts, T_R), xtol=1e-13, rtol=1e-15) if Ts != T_R else T_R
    assert min(Ts, T_R) - 1e-9 <= x <= max(Ts, T_R) + 1e-9
    assert x == pytest.approx(ref, rel=1e-10, abs=1e-9)


@given(T=st.floats(200, 4000))
def test_enthalpy_inverse(T):
    C, mL, T_R, a, b = 2e-7, 5e-5, 300.0, 1658.0, 1723.0
    H = K._enthalpy(T, C, mL, T_R, a, b)
    assert K._temperature_of_enthalpy(H, C, mL, T_R, a, b) == pytest.approx(T, rel=1e-12)
    # apparent heat capacity: dH/dT = C + mL/(b - a) in the mushy range
    if a + 1 < T < b - 1:
        dH = K._enthalpy(T + 0.5, C, mL, T_R, a, b) - K._enthalpy(T - 0.5, C, mL, T_R, a, b)
        assert dH == pytest.approx(C + mL / (b - a), rel=1e-9)


def brute_exposure(path, c, R, t):
    """Is point c inside the beam at times t (dense sampling)?"""
    xy = path.position(t)
    return path.is_on(t) & (np.linalg.norm(xy - c, axis=1) <= R)


@given(seed=st.integers(0, 2 ** 31))
@settings(max_examples=20)
def test_exposure_intervals_match_sampling(seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1e-3, (5, 2))
    path = LaserPath(pts, speed=rng.uniform(0.2, 3), on=rng.random(4) < 0.7, jump_speed=5.0)
    c = rng.uniform(0, 1e-3, (40, 2))
    R = 1e-4
    part, a, b = exposure_intervals(path, c, R)
    t = np.linspace(0, path.end_time, 20001)
    dtt = t[1] - t[0]
    for q in range(len(c)):
        inside = brute_exposure(path, c[q], R, t)
        total = np.sum(np.minimum(b[part == q], path.end_time) - a[part == q])
        assert abs(total - inside.sum() * dtt) <= 4 * dtt


def test_source_step_matches_numpy_twin():
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(0, 1e-3, (300, 2)), rng.uniform(0, 5e-5, 300)])
    r = rng.uniform(5e-6, 25e-6, 300)
    path = raster((5e-4, 5e-4), 6e-4, 5e-5, speed=1.0)
    for model in ("seed", "conserving"):
        src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5, laser_model=model)
        m = len(src.iv_part)
        idx = np.zeros(m, np.int64)
        E = np.zeros(m)
        beam = K.Beam(src.iv_part, src.iv_in, src.iv_out, src.coef, src.Gt, src.Gv, src.use_G,
                      cursor=np.zeros(2, np.int64), active=np.zeros(m, np.int64), idx=idx, E=E)
        grid = np.linspace(0, path.end_time, 997)
        total = 0.0
        for a, b in zip(grid[:-1], grid[1:]):
            cnt = K._source_step(a, b, beam)
            got = np.zeros(len(r))
            np.add.at(got, idx[:cnt], E[:cnt])
            np.testing.assert_allclose(got, src.energy(a, b), rtol=1e-9, atol=1e-18)
            total += got.sum()
        if model == "conserving":  # exactly Q times the time the beam sees some sphere
            lit = np.zeros(len(grid) - 1)
            seen = src.energy(0, path.end_time).sum()
            assert total == pytest.approx(seen, rel=1e-12)
            t = np.linspace(0, path.end_time, 200001)
            anyone = np.zeros(len(t), bool)
            for p_, a_, b_ in zip(src.iv_part, src.iv_in, src.iv_out):
                anyone |= (t >= a_) & (t < b_)
            assert total == pytest.approx(100.0 * anyone.mean() * path.end_time, rel=2e-3)
            del lit


def test_visible_from_above():
    pos = np.array([[0, 0, 0], [0, 0, 2e-5], [5e-5, 0, 0]], float)
    r = np.array([1e-5, 1e-5, 1e-5])
    assert visible_from_above(pos, r).tolist() == [False, True, True]


def test_time_grid_restarts_at_events():
    blocks = time_grid(1.0, 0.3, events=[0.25, 0.5])
    edges = [a for a, n, h in blocks] + [1.0]
    assert edges == [0.0, 0.25, 0.5, 1.0]
    for a, n, h in blocks:
        assert h <= 0.3 and n * h == pytest.approx(next(e for e in edges if e > a) - a)


def test_pcg_kernel_matches_direct_solve():
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve
    from porosim_thermal.integrate import _CG
    rng = np.random.default_rng(7)
    net, _ = random_network(rng, 200, conduct=(1e-7, 1e-4))
    M = (sp.diags(net.C / 1e-5) + net.matrix()).tocsr()
    b = rng.uniform(0, 1, 200)
    x = _CG(M).solve(b, np.zeros(200))
    np.testing.assert_allclose(x, spsolve(M.tocsc(), b), rtol=1e-9)


def test_bond_time_is_the_exact_crossing_for_linear_heating():
    """Two touching spheres under a stationary beam heat linearly (no conduction): the bond
    forms when the slower one crosses T_S, found exactly by the in-step interpolation."""
    r = np.array([10e-6, 20e-6])
    C = 4 / 3 * np.pi * r ** 3 * 8000 * 500
    net = Network(C, 0.0, [0], [1], [0.0], True, 300.0)
    T0 = np.array([300.0, 500.0])
    path = LaserPath.spot([0, 0], 1e-4)
    pos = np.array([[0, 0, 0], [3e-5, 0, 0]], float)
    src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5)
    rate = 100.0 / (4 / 3 * np.pi * (5e-5) ** 3 * 8000 * 500)
    res = integrate(net, src, Physics(bond_temperature=1000.0), T0, duration=1e-4, dt=3e-6,
                    integrator="explicit", output_times=[1e-4])
    t_star = (1000.0 - 300.0) / rate      # sphere 0 is the later one
    assert res.bond_time[0] == pytest.approx(t_star, rel=1e-9)
    assert res.sphere_bond_time.tolist() == pytest.approx([t_star, t_star], rel=1e-9)
