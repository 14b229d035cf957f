"""Exact cases: exponentials, lumped cooling, energy budget, linear steady state, convergence order."""

import numpy as np
import pytest
from scipy.linalg import expm

from porosim_thermal.assembly import Network
from porosim_thermal._driver import Physics, integrate
from porosim_thermal.path import LaserPath
from porosim_thermal.source import Source, beam_source

SCHEMES = ("explicit", "backward-euler", "crank-nicolson")
AMP = {"explicit": lambda x: 1 - x, "backward-euler": lambda x: 1 / (1 + x),
       "crank-nicolson": lambda x: (1 - x / 2) / (1 + x / 2)}


def cap(r):
    return 4 / 3 * np.pi * r ** 3 * 8000.0 * 500.0


@pytest.mark.parametrize("scheme", SCHEMES)
def test_two_particles_relax_as_exact_exponential(scheme):
    C = cap(np.array([14e-6, 20e-6]))
    k = 3.33e-4
    net = Network(C, 0.0, [0], [1], [k], True, 300.0)
    T0 = np.array([1500.0, 300.0])
    lam = k * (1 / C[0] + 1 / C[1])
    D = 3.0 / lam
    h = 0.02 / lam
    n = int(round(D / h))
    r = integrate(net, Source.none(2), Physics(), T0, duration=D, dt=h, integrator=scheme,
                  output_times=[D])
    # the difference decays by exactly the scheme's amplification factor per step
    got = r.final[0] - r.final[1]
    assert got == pytest.approx((T0[0] - T0[1]) * AMP[scheme](lam * h) ** n, rel=1e-9)
    # and approaches the exact exponential
    exact = (T0[0] - T0[1]) * np.exp(-lam * D)
    assert got == pytest.approx(exact, rel=0.05 if scheme != "crank-nicolson" else 1e-3)
    # conduction conserves energy
    assert C @ r.final == pytest.approx(C @ T0, rel=1e-13)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_lone_particle_cools_at_lumped_rate(scheme):
    C = cap(np.array([14.14e-6]))
    kb = 5.82e-6
    net = Network(C, kb, [], [], [], True, 300.0)
    rate = kb / C[0]
    h = 0.01 / rate
    D = 200 * h
    r = integrate(net, Source.none(1), Physics(), np.array([1300.0]), duration=D, dt=h,
                  integrator=scheme, output_times=np.linspace(0, D, 5))
    assert r.final[0] - 300 == pytest.approx(1000 * AMP[scheme](rate * h) ** 200, rel=1e-10)
    assert r.final[0] - 300 == pytest.approx(1000 * np.exp(-rate * D), rel=0.02)
    # convected energy equals the drop in stored energy
    assert r.budget[-1, 1] == pytest.approx(C[0] * 1000 - r.budget[-1, 4], rel=1e-10)


def small_bed():
    rng = np.random.default_rng(5)
    n = 40
    pos = np.column_stack([rng.uniform(0, 3e-4, n), rng.uniform(0, 3e-4, n), rng.uniform(0, 3e-5, n)])
    r = rng.uniform(8e-6, 20e-6, n)
    i = np.arange(1, n)
    j = np.array([rng.integers(0, q) for q in range(1, n)])
    return pos, r, i, j


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("model", ["seed", "conserving"])
def test_energy_budget_exact_without_convection(scheme, model):
    pos, r, i, j = small_bed()
    C = cap(r)
    net = Network(C, 0.0, i, j, 3.33e-4, True, 300.0)
    path = LaserPath([[0, 1.5e-4], [3e-4, 1.5e-4], [3e-4, 2.5e-4], [0, 2.5e-4]], speed=1.0,
                     on=[True, False, True])
    src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5, laser_model=model)
    stab, mono, _ = net.explicit_limits()
    dt = 0.9 * mono if scheme == "explicit" else 2e-6
    r_ = integrate(net, src, Physics(), np.full(len(r), 300.0), duration=path.end_time, dt=dt,
                   integrator=scheme, output_times=np.linspace(0, path.end_time, 7))
    stored, absorbed = r_.budget[:, 4], r_.budget[:, 0]
    assert absorbed[-1] > 0
    np.testing.assert_allclose(stored, absorbed, rtol=1e-11, atol=1e-13 * absorbed[-1])
    assert np.allclose(C @ (r_.final - 300.0), absorbed[-1], rtol=1e-11)


def test_energy_budget_with_all_losses_closes():
    pos, r, i, j = small_bed()
    C = cap(r)
    free = np.ones(len(r), bool)
    free[0] = False
    net = Network(C, 5.82e-6, i, j, 3.33e-4, free, 300.0)
    path = LaserPath([[0, 1.5e-4], [3e-4, 1.5e-4]], speed=0.5)
    src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5, free=free)
    ph = Physics(hr=0.4 * 5.67e-8 * 4 * np.pi * r ** 2, mL=cap(r) / 500 * 2.7e5)
    for scheme in SCHEMES:
        dt = 0.9 * net.explicit_limits()[1] if scheme == "explicit" else 2e-6
        res = integrate(net, src, ph, np.full(len(r), 300.0), duration=1.2 * path.end_time, dt=dt,
                        integrator=scheme, output_times=[1.2 * path.end_time])
        a, cv, rad, bd, s = res.budget[-1]
        assert rad > 0 and cv > 0 and bd > 0
        assert s == pytest.approx(a - cv - rad - bd, rel=1e-10)


@pytest.mark.parametrize("scheme", ["backward-euler", "crank-nicolson"])
def test_chain_with_fixed_ends_reaches_linear_steady_state(scheme):
    n = 12
    r = np.random.default_rng(2).uniform(5e-6, 25e-6, n)
    free = np.ones(n, bool)
    free[[0, -1]] = False
    net = Network(cap(r), 0.0, np.arange(n - 1), np.arange(1, n), 3.33e-4, free, 300.0)
    T0 = np.full(n, 300.0)
    T0[0], T0[-1] = 400.0, 1000.0
    res = integrate(net, Source.none(n), Physics(), T0, duration=0.05, dt=1e-4, integrator=scheme,
                    output_times=[0.05])
    np.testing.assert_allclose(res.final, np.linspace(400, 1000, n), rtol=1e-9)
    # steady flux through the chain: k dT per link, into the cold end, out of the hot end
    assert np.all(np.isfinite(res.budget))


def piecewise_exact(net, src_power, T0, times):
    """Exact solution for piecewise-constant source powers (expm of the dense system)."""
    A = net.matrix().toarray()
    Ci = 1 / net.C
    M = Ci[:, None] * A
    T = T0.copy()
    t_prev = 0.0
    for t, P in zip(times, src_power):
        f = Ci * (net.kb * net.T_R + P)
        Tstar = np.linalg.solve(M, f)
        T = Tstar + expm(-M * (t - t_prev)) @ (T - Tstar)
        t_prev = t
    return T


@pytest.mark.parametrize("scheme,order", [("explicit", 1), ("backward-euler", 1), ("crank-nicolson", 2)])
def test_convergence_order(scheme, order):
    r = np.array([10e-6, 14e-6, 18e-6, 12e-6])
    C = cap(r)
    net = Network(C, 5.82e-6, [0, 1, 2], [1, 2, 3], [2e-5, 1e-5, 3e-5], True, 300.0)
    D = 2e-4
    pos = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float) * 1e-3
    path = LaserPath.spot([0, 0], 0.5 * D, start_time=0.25 * D)
    src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5)
    P = np.zeros(4)
    P[0] = 100.0 * r[0] ** 3 / 5e-5 ** 3
    exact = piecewise_exact(net, [np.zeros(4), P, np.zeros(4)], np.full(4, 300.0),
                            [0.25 * D, 0.75 * D, D])
    errs = []
    dts = D / np.array([40, 80, 160, 320])
    for dt in dts:
        res = integrate(net, src, Physics(), np.full(4, 300.0), duration=D, dt=dt, integrator=scheme,
                        output_times=[D])
        errs.append(np.abs(res.final - exact).max())
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(order, abs=0.15), (errs, slope)
