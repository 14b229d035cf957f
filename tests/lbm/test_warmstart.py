"""Warm starts: the start state has the requested moments (the populations; the coarse
pressure and momentum carried over), reading one step ahead equals taking the step (the
pair mean that cancels the warm start's period-2 modes), a warm-started run ends at the
cold run's permeability, and the default rule (``warm_start="auto"``)."""

import warnings

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim.errors import ParameterError
from porosim_lbm import solver as lbm_solver
from porosim_lbm import warmstart
from porosim_lbm._driver import FlowProblem
from porosim_lbm._pores import PoreProblem
from porosim_lbm.lattice import CS2

from . import mpi_cases, naive

SHAPE = (6, 5, 4)
CENTRE, RADIUS = np.array([2.7, 2.4, 3.2]), 1.9


@pytest.mark.parametrize("streaming", ["two", "aa"])
def test_start_state_has_the_given_moments(streaming):
    rng = np.random.default_rng(0)
    solid = rng.random((6, 5, 4)) < 0.3
    p = FlowProblem(solid, (True, True, True), streaming=streaming)
    drho = rng.normal(0, 1e-3, solid.shape)
    j = rng.normal(0, 1e-3, (3,) + solid.shape)
    force = 1e-5
    p.initialise(force, (drho, j))
    rho, u = p.fields(force)
    fl = ~solid
    np.testing.assert_allclose(rho[fl], 1 + drho[fl], rtol=0, atol=1e-15)
    np.testing.assert_allclose(u[:, fl], j[:, fl] / (1 + drho[fl]), rtol=1e-12, atol=1e-18)


def _started(cls, solid, streaming, boundary="cli", force=1e-4, steps=10):
    """A problem on ``solid`` (periodic) from a random start, ``steps`` steps on."""
    rng = np.random.default_rng(1)
    drho = rng.normal(0, 1e-4, solid.shape)
    j = rng.normal(0, 1e-4, (3,) + solid.shape)
    p = cls(solid, (True, True, True), streaming=streaming, tau=0.7, boundary=boundary,
            spheres=([CENTRE], [RADIUS]))
    p.initialise(force, (np.where(solid, 0, drho), np.where(solid, 0, j)))
    p.steps(steps, force)
    return p


@pytest.mark.parametrize("boundary", ["halfway", "cli", "bouzidi"])
def test_reading_ahead_equals_taking_the_step(boundary):
    """The AA layout's read-ahead (the moments of what the next odd step pulls, link fix
    included) gives the sums and fields one step later: against the two-lattice problem
    that takes that step, and the pore list against the dense AA kernel."""
    solid = naive.voxelise([CENTRE], [RADIUS], SHAPE, (True, True, True))
    force = 1e-4
    two = _started(FlowProblem, solid, "two", boundary, force)
    aa = _started(FlowProblem, solid, "aa", boundary, force)
    pores = _started(PoreProblem, solid, "aa", boundary, force)
    two.steps(1, force)
    want_sums, (want_rho, want_u) = two.monitor(force), two.fields(force)
    for p in (aa, pores):
        sums, (rho, u) = p.monitor_ahead(force, fields=True)
        np.testing.assert_allclose(sums, want_sums, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(rho, want_rho, rtol=1e-13)
        np.testing.assert_allclose(u, want_u, rtol=1e-9, atol=1e-17)
        assert p.monitor_ahead(force) == sums           # the sums alone: the same numbers
        before = p.populations().copy()
        p.monitor_ahead(force)
        assert np.array_equal(p.populations()[:, ~solid], before[:, ~solid])  # state untouched
    # and the time really moved: the sums one step ahead differ from the sums now
    assert aa.monitor(force) != pytest.approx(want_sums, rel=1e-9)


def test_mean_fields_average_now_and_the_next_step():
    solid = naive.voxelise([CENTRE], [RADIUS], SHAPE, (True, True, True))
    force = 1e-4
    for cls, streaming in ((FlowProblem, "two"), (FlowProblem, "aa"), (PoreProblem, "aa")):
        p = _started(cls, solid, streaming, force=force)
        ref = _started(FlowProblem, solid, "two", force=force)
        rho0, u0 = ref.fields(force)
        ref.steps(1, force)
        rho1, u1 = ref.fields(force)
        rho, u = p.mean_fields(force)
        np.testing.assert_allclose(rho, 0.5 * (rho0 + rho1), rtol=1e-13)
        np.testing.assert_allclose(u, 0.5 * (u0 + u1), rtol=1e-9, atol=1e-17)


def _coarse(pressure, drive, velocity=None):
    nz, ny, nx = pressure.shape
    u = np.zeros((3,) + pressure.shape) if velocity is None else velocity
    return xr.Dataset({"pressure": (("z", "y", "x"), pressure),
                       "velocity": (("component", "z", "y", "x"), u)}, attrs={"drive": drive})


@pytest.mark.parametrize("drive", ["pressure", "force"])
def test_start_state_carries_the_coarse_pressure(drive):
    """A coarse pressure falling linearly along z by G (Pa/m): the fine density deviation
    falls by g_lat / CS2 per cell in the pressure drive (the drop the run imposes), and is
    flat in the force drive (there the force carries the mean gradient)."""
    G, dx_f, g_lat = 2.0e3, 1e-5, 3e-6
    nc, nf, nb = 8, 16, 3
    zc = (np.arange(nc) + 0.5) * 2 * dx_f
    p = -G * (zc - zc.mean())[:, None, None] * np.ones((nc, nc, nc))
    p[3, 2, 5] = np.nan                                   # a solid cell: no pressure there
    solver = porosim.solver("lbm", pressure_gradient=G)
    fluid = np.ones((nf + (2 * nb if drive == "pressure" else 0), nf, nf), dtype=bool)
    fluid[nb + 5, 4, 4] = False
    drho, j = warmstart.start_state(_coarse(p, drive), (nf, nf, nf), dx_f, solver, (0, 1, 2),
                                    [0, 1, 2], nb if drive == "pressure" else 0, g_lat, fluid)
    assert drho.shape == fluid.shape and j.shape == (3,) + fluid.shape
    assert not j.any()                                    # the coarse fluid was at rest
    assert drho[~fluid].max() == 0.0
    inner = slice(nb + 1, nb + nf - 1) if drive == "pressure" else slice(1, nf - 1)
    d = drho[inner, 2, 2]
    if drive == "pressure":
        np.testing.assert_allclose(np.diff(d), -g_lat / CS2, rtol=1e-9)
        np.testing.assert_allclose(drho[:nb, 1, 1], drho[nb, 1, 1])        # open buffers
        np.testing.assert_allclose(drho[-nb:, 1, 1], drho[nb + nf - 1, 1, 1])
    else:
        assert np.ptp(d) < 1e-9 * g_lat / CS2


@pytest.mark.parametrize("axis,perm,order", [("z", (0, 1, 2), [0, 1, 2]),
                                             ("x", (2, 1, 0), [2, 1, 0])])
def test_start_state_carries_the_coarse_momentum(axis, perm, order):
    """A uniform coarse velocity U (m/s) along the flow axis: the fine lattice momentum is
    U / s_u along the internal z (s_u = dx^2 G nu / (mu g_lat), the fields' scale), zero in
    solids and across; the open buffers carry the end plane's mean flux."""
    G, dx_f, g_lat, U = 2.0e3, 1e-5, 3e-6, 1e-3
    nc, nf, nb = 8, 16, 2
    a = "xyz".index(axis)
    vel = np.zeros((3, nc, nc, nc))
    vel[a] = U
    solver = porosim.solver("lbm", pressure_gradient=G, tau=0.8, axis=axis)
    fluid = np.ones((nf + 2 * nb, nf, nf), dtype=bool)
    fluid[nb + 5, 4, :8] = False
    drho, j = warmstart.start_state(_coarse(np.zeros((nc, nc, nc)), "pressure", vel),
                                    (nf, nf, nf), dx_f, solver, perm, order, nb, g_lat, fluid)
    s_u = dx_f ** 2 * G * (0.8 - 0.5) / 3 / (solver.viscosity * g_lat)
    assert np.all(j[:2] == 0) and np.all(j[2][~fluid] == 0)
    np.testing.assert_allclose(j[2][nb:-nb][fluid[nb:-nb]], U / s_u, rtol=1e-12)
    flux = U / s_u * fluid[nb].mean()
    np.testing.assert_allclose(j[2][:nb], flux, rtol=1e-12)
    np.testing.assert_allclose(j[2][-nb:], U / s_u * fluid[-nb - 1].mean(), rtol=1e-12)


@pytest.mark.parametrize("drive", ["force", "pressure"])
def test_warm_start_ends_at_the_cold_permeability(drive):
    p = mpi_cases.packing(drive)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cold = porosim.solver("lbm", resolution=16, tolerance=1e-7,
                              warm_start=False).run(p, ["flow"])
        warm = porosim.solver("lbm", resolution=16, tolerance=1e-7, warm_start=True).run(p, ["flow"])
    assert warm.attrs["warm_start_resolution"] == 8 and warm.attrs["warm_start_steps"] > 0
    assert cold.attrs["warm_start_resolution"] == 0
    assert float(warm["permeability"]) == pytest.approx(float(cold["permeability"]), rel=1e-5)


def test_pair_mean_removes_the_period_2_error_of_a_warm_start(monkeypatch):
    """At 24^3 in the pressure drive a warm start measured with single steps stays 3.5e-5
    off the cold k after 600 steps (a period-2 mode); the pair mean lands within 1e-6."""
    p = mpi_cases.packing("pressure")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kw = dict(resolution=24, tolerance=1e-9, max_steps=600)
        cold = float(porosim.solver("lbm", resolution=24, tolerance=1e-9,
                                    max_steps=20000).run(p, ["flow"])["permeability"])
        warm = float(porosim.solver("lbm", **kw, warm_start=True).run(p, ["flow"])["permeability"])
        solve = lbm_solver.solve
        monkeypatch.setattr(lbm_solver, "solve", lambda *a, **k: solve(*a, **{**k, "pair_mean": False}))
        single = float(porosim.solver("lbm", **kw, warm_start=True).run(p, ["flow"])["permeability"])
    assert abs(warm / cold - 1) < 1e-6
    assert abs(single / cold - 1) > 1e-5          # what the pair mean is there for


def test_warm_start_auto_is_on_from_the_measured_resolution():
    n = lbm_solver.WARM_FROM
    assert porosim.solver("lbm").warm_start == "auto"          # the default
    assert not porosim.solver("lbm").warm_starts()              # at the default 64^3: cold
    assert porosim.solver("lbm", warm_start="auto").warm_start == "auto"
    assert porosim.solver("lbm", resolution=n, warm_start="auto").warm_starts()
    assert not porosim.solver("lbm", resolution=n - 1, warm_start="auto").warm_starts()
    assert not porosim.solver("lbm", resolution=n, warm_start="auto").warm_starts(ranks=2)
    assert porosim.solver("lbm", resolution=16, warm_start=True).warm_starts()
    assert not porosim.solver("lbm", resolution=4 * n, warm_start=False).warm_starts()


def test_warm_start_auto_below_the_threshold_runs_cold():
    p = mpi_cases.packing("force")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = porosim.solver("lbm", resolution=12, tolerance=1e-4,
                            warm_start="auto").run(p, ["flow"])
    assert ds.attrs["warm_start_resolution"] == 0 and ds.attrs["warm_start_steps"] == 0


def test_warm_start_must_be_a_bool_or_auto():
    with pytest.raises(ParameterError, match="warm_start='yes' is invalid: give True, False or 'auto'"):
        porosim.solver("lbm", warm_start="yes")


def _brute_distance(centres, radii, shape, periodic, walls, reach):
    nz, ny, nx = shape
    z, y, x = np.meshgrid(*(np.arange(n) + 0.5 for n in shape), indexing="ij")
    pts = np.stack([x, y, z], axis=-1)
    out = np.full(shape, float(reach))
    n = np.array([nx, ny, nz], dtype=float)
    for c, r in zip(centres, radii):
        d = pts - c
        for a in range(3):
            if periodic[a]:
                d[..., a] -= n[a] * np.rint(d[..., a] / n[a])   # the nearest image
        out = np.minimum(out, np.sqrt((d ** 2).sum(-1)) - r)
    for a in walls:
        face = np.minimum(pts[..., a], n[a] - pts[..., a])
        out = np.minimum(out, face)
    return np.maximum(out, 0.0)


@pytest.mark.parametrize("periodic,walls", [((True, True, True), ()),
                                            ((False, True, True), (0,)),
                                            ((True, False, False), (1, 2))])
def test_wall_distance_against_all_images(periodic, walls):
    """Distance to the nearest sphere surface or wall face, against a brute force over the
    nearest periodic image; a sphere larger than the box and one crossing the boundary."""
    rng = np.random.default_rng(3)
    shape = (7, 9, 11)
    centres = rng.uniform(0, 1, (6, 3)) * np.array([11, 9, 7])
    radii = rng.uniform(0.5, 2.5, 6)
    centres[0], radii[0] = [10.8, 0.3, 6.9], 1.7          # across the corner
    centres[1], radii[1] = [5.0, 4.0, 3.0], 6.5           # larger than the box along z
    reach = 2.0
    got = warmstart.wall_distance(centres, radii, shape, periodic, walls, reach)
    want = _brute_distance(centres, radii, shape, periodic, walls, reach)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert (got == 0).any() and (got > 0).any()


def test_start_state_interpolates_the_velocity_over_the_wall_distance():
    """A Poiseuille-like coarse field u = U d (with d the coarse wall distance) carried to the
    fine grid as u / d: the fine velocity is U d_fine (exact where the interpolation of a
    constant ratio is exact), not the coarse staircase's profile."""
    G, tau, U = 1.0e3, 0.8, 2e-3
    nc, nf = 8, 16
    centres_f = np.array([[8.0, 8.0, 8.0]])
    radii_f = np.array([5.0])
    periodic = (True, True, True)
    d_c = warmstart.wall_distance(centres_f / 2, radii_f / 2, (nc,) * 3, periodic)
    solid_c = np.zeros((nc,) * 3, bool)
    solid_c[d_c == 0] = True
    vel = np.zeros((3, nc, nc, nc))
    vel[2] = np.where(solid_c, np.nan, U * np.maximum(d_c, warmstart.MIN_DISTANCE))
    p = np.where(solid_c, np.nan, 0.0)
    ds = _coarse(p, "force", vel)
    dx_f = 1e-5
    ds.attrs["lattice_spacing"] = 2 * dx_f
    solver = porosim.solver("lbm", pressure_gradient=G, tau=tau)
    d_f = warmstart.wall_distance(centres_f, radii_f, (nf,) * 3, periodic)
    fluid = d_f > 0
    g_lat = 1e-6
    _, j = warmstart.start_state(ds, (nf,) * 3, dx_f, solver, (0, 1, 2), [0, 1, 2], 0, g_lat,
                                 fluid, (centres_f, radii_f, periodic, ()))
    s_u = dx_f ** 2 * G * (tau - 0.5) / 3 / (solver.viscosity * g_lat)
    np.testing.assert_allclose(j[2][fluid] * s_u, U * d_f[fluid] / 2, rtol=1e-9)


@pytest.mark.parametrize("fine", [(16, 12, 10), (7, 9, 5), (8, 8, 8)])
def test_separable_resample_equals_trilinear_map_coordinates(fine):
    from scipy import ndimage
    arr = np.random.default_rng(2).normal(size=(8, 6, 5))
    coords = np.meshgrid(*[(np.arange(n) + 0.5) * (m / n) - 0.5 for n, m in zip(fine, arr.shape)],
                         indexing="ij")
    want = ndimage.map_coordinates(arr, coords, order=1, mode="nearest")
    np.testing.assert_allclose(warmstart._resample(arr, fine), want, rtol=0, atol=1e-13)
