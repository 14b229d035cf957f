"""Stiff beds: computed explicit limits, refusal above them, maximum principle, no NaN, adaptive BDF."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from porosim.errors import ParameterError
from porosim_thermal.assembly import Network
from porosim_thermal.integrate import Physics, integrate
from porosim_thermal.path import LaserPath
from porosim_thermal.source import Source, beam_source


def cap(r):
    return 4 / 3 * np.pi * r ** 3 * 8000.0 * 500.0


@st.composite
def beds(draw, max_n=30):
    """Random networks: radii log-uniform in [1 um, 50 um], conductances over six decades."""
    n = draw(st.integers(2, max_n))
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    r = np.exp(rng.uniform(np.log(1e-6), np.log(50e-6), n))
    if draw(st.booleans()):
        r[rng.integers(0, n)] = 1e-6   # always one 1 um sphere in half the cases
    parent = [int(rng.integers(0, q)) for q in range(1, n)]
    i, j = list(range(1, n)), parent
    extra = draw(st.integers(0, n))
    for _ in range(extra):
        a, b = (int(x) for x in rng.integers(0, n, 2))
        if a != b and {(a, b), (b, a)}.isdisjoint(zip(i, j)):
            i.append(a)
            j.append(b)
    k = 10 ** rng.uniform(-9, -3, len(i))         # 1e-9 .. 1e-3 W/K
    kb = draw(st.sampled_from([0.0, 5.82e-6, 1e-8]))
    free = np.ones(n, bool)
    if draw(st.booleans()) and n > 2:
        free[rng.integers(0, n)] = False
    T0 = rng.uniform(300.0, 3000.0, n)
    return Network(cap(r), kb, i, j, k, free, 300.0), T0


def bounds(net, T0):
    lo, hi = T0.min(), T0.max()
    if np.any(net.kb > 0):
        lo, hi = min(lo, net.T_R), max(hi, net.T_R)
    return lo, hi


@given(bed=beds())
@settings(max_examples=30)
def test_maximum_principle_explicit_at_the_monotone_limit(bed):
    net, T0 = bed
    stab, mono, _ = net.explicit_limits()
    assert mono <= stab
    res = integrate(net, Source.none(net.n), Physics(), T0, duration=60 * mono, dt=mono,
                    integrator="explicit", output_times=np.linspace(0, 60 * mono, 7))
    lo, hi = bounds(net, T0)
    assert np.all(np.isfinite(res.temperature))
    assert res.temperature.min() >= lo - 1e-9 * hi
    assert res.temperature.max() <= hi + 1e-9 * hi


@given(bed=beds(), factor=st.sampled_from([1.0, 1e3, 1e6]))
@settings(max_examples=30)
def test_backward_euler_bounded_at_any_step(bed, factor):
    net, T0 = bed
    _, mono, _ = net.explicit_limits()
    dt = factor * mono
    res = integrate(net, Source.none(net.n), Physics(), T0, duration=20 * dt, dt=dt,
                    integrator="backward-euler", output_times=np.linspace(0, 20 * dt, 5))
    lo, hi = bounds(net, T0)
    assert np.all(np.isfinite(res.temperature))
    assert res.temperature.min() >= lo - 1e-8 * hi
    assert res.temperature.max() <= hi + 1e-8 * hi


@given(bed=beds(), factor=st.sampled_from([1.0, 2.0, 1e3, 1e6]))
@settings(max_examples=30)
def test_crank_nicolson_stable_and_monotone_below_twice_the_limit(bed, factor):
    net, T0 = bed
    _, mono, _ = net.explicit_limits()
    dt = factor * mono
    res = integrate(net, Source.none(net.n), Physics(), T0, duration=20 * dt, dt=dt,
                    integrator="crank-nicolson", output_times=np.linspace(0, 20 * dt, 5))
    assert np.all(np.isfinite(res.temperature))
    # energy norm of the departure from equilibrium never grows (A-stability)
    Tinf = T0.copy()
    if np.all(net.free):
        Tinf[:] = net.T_R if np.any(net.kb > 0) else net.C @ T0 / net.C.sum()
        norms = [np.sqrt(net.C @ (T - Tinf) ** 2) for T in res.temperature]
        assert all(b <= a * (1 + 1e-9) + 1e-9 for a, b in zip(norms, norms[1:]))
    lo, hi = bounds(net, T0)
    if factor <= 2.0:
        assert res.temperature.min() >= lo - 1e-8 * hi
        assert res.temperature.max() <= hi + 1e-8 * hi


def test_explicit_refuses_a_step_above_the_stability_limit():
    r = np.array([25e-6, 25e-6, 1e-6])
    net = Network(cap(r), 5.82e-6, [0, 1], [1, 2], 3.33e-4, True, 300.0)
    stab, mono, arg = net.explicit_limits()
    assert arg == 2   # the 1 um sphere sets the limit
    with pytest.raises(ParameterError, match="dt=.*unstable above the limit"):
        integrate(net, Source.none(3), Physics(), np.full(3, 500.0), duration=1e-4, dt=1.05 * stab,
                  integrator="explicit")
    with pytest.warns(RuntimeWarning, match="monotone limit"):
        integrate(net, Source.none(3), Physics(), np.full(3, 500.0), duration=50 * stab,
                  dt=0.5 * (mono + stab), integrator="explicit")


def test_explicit_limit_falls_as_rmin_cubed():
    lims = []
    for rs in (1e-6, 2e-6, 4e-6):
        r = np.array([25e-6, 25e-6, rs])
        net = Network(cap(r), 5.82e-6, [0, 1], [1, 2], 3.33e-4, True, 300.0)
        lims.append(net.explicit_limits()[1])
    assert lims[1] / lims[0] == pytest.approx(8, rel=1e-2)
    assert lims[2] / lims[1] == pytest.approx(8, rel=1e-2)
    assert lims[0] == pytest.approx(cap(np.array([1e-6]))[0] / (3.33e-4 + 5.82e-6), rel=1e-9)


def test_one_micron_sphere_bed_runs_explicit_and_implicit():
    rng = np.random.default_rng(0)
    n = 60
    r = rng.uniform(5e-6, 25e-6, n)
    r[17] = 1e-6
    i = np.arange(1, n)
    j = np.array([rng.integers(0, q) for q in range(1, n)])
    pos = np.column_stack([rng.uniform(0, 2e-4, (n, 2)), np.zeros(n)])
    net = Network(cap(r), 5.82e-6, i, j, 3.33e-4, True, 300.0)
    path = LaserPath([[0, 1e-4], [2e-4, 1e-4]], speed=1.0)
    src = beam_source(path, pos, r, laser_power=100.0, laser_radius=5e-5)
    stab, mono, _ = net.explicit_limits()
    assert mono < 1e-7
    ex = integrate(net, src, Physics(), np.full(n, 300.0), duration=path.end_time, dt=0.9 * mono,
                   integrator="explicit", output_times=[path.end_time])
    be = integrate(net, src, Physics(), np.full(n, 300.0), duration=path.end_time, dt=1e-6,
                   integrator="backward-euler", output_times=[path.end_time])
    assert np.all(np.isfinite(ex.final)) and ex.final.max() > 600
    assert ex.final.min() >= 300 - 1e-9
    np.testing.assert_allclose(be.final, ex.final, rtol=0.05)


def _one_sphere_with_a_late_short_pulse():
    r = np.array([14e-6])
    net = Network(cap(r), 5.82e-6, [], [], [], True, 300.0)
    path = LaserPath.spot([0, 0], 1e-4, start_time=4e-3)
    src = beam_source(path, np.zeros((1, 3)), r, laser_power=100.0, laser_radius=5e-5)
    return net, src, r


def test_library_bdf_without_max_step_misses_the_beam():
    """The pitfall this package avoids: a point-sampled source and an adaptive step."""
    net, src, r = _one_sphere_with_a_late_short_pulse()
    rhs = lambda t, y: (src.rate(t) + net.kb * (300.0 - y)) / net.C
    sol = solve_ivp(rhs, (0, 1e-2), [300.0], method="BDF")
    assert sol.success
    assert np.max(sol.y) < 301.0    # "successfully" returned ambient: the pulse was stepped over


def test_porosim_bdf_cannot_step_over_the_beam():
    net, src, r = _one_sphere_with_a_late_short_pulse()
    res = integrate(net, src, Physics(), np.array([300.0]), duration=1e-2, dt=1e-4,
                    integrator="bdf", output_times=[4.1e-3, 1e-2])
    cn = integrate(net, src, Physics(), np.array([300.0]), duration=1e-2, dt=1e-6,
                   integrator="crank-nicolson", output_times=[4.1e-3, 1e-2])
    assert res.temperature[0, 0] > 1000
    np.testing.assert_allclose(res.temperature, cn.temperature, rtol=1e-4)
    assert res.peak[0] > 1000
    # the exact absorbed energy is recorded as well
    assert res.budget[-1, 0] == pytest.approx(100.0 * (14 / 50) ** 3 * 1e-4, rel=1e-12)


def test_no_nan_from_extreme_inputs():
    r = np.array([1e-6, 50e-6])
    net = Network(cap(r), 0.0, [0], [1], [1e-3], True, 300.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for scheme in ("backward-euler", "crank-nicolson"):
            res = integrate(net, Source.none(2), Physics(hr=np.array([1e-12, 1e-9])), np.array([1e4, 300.0]),
                            duration=1.0, dt=1e-1, integrator=scheme)
            assert np.all(np.isfinite(res.temperature))
