"""Warm starts: the start state has the requested moments (the populations; the coarse
pressure carried over, no momentum), a warm-started run ends at the cold run's permeability,
and the default rule (``warm_start="auto"``)."""

import warnings

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim.errors import ParameterError
from porosim_lbm import solver as lbm_solver
from porosim_lbm import warmstart
from porosim_lbm._driver import FlowProblem
from porosim_lbm.lattice import CS2

from . import mpi_cases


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


def _coarse(pressure, drive):
    nz, ny, nx = pressure.shape
    return xr.Dataset({"pressure": (("z", "y", "x"), pressure)}, attrs={"drive": drive})


@pytest.mark.parametrize("drive", ["pressure", "force"])
def test_start_state_carries_the_coarse_pressure_and_no_momentum(drive):
    """A coarse pressure falling linearly along z by G (Pa/m): the fine density deviation
    falls by g_lat / CS2 per cell in the pressure drive (the drop the run imposes), and is
    flat in the force drive (there the force carries the mean gradient); j = 0."""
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
    assert not j.any()
    assert drho[~fluid].max() == 0.0
    inner = slice(nb + 1, nb + nf - 1) if drive == "pressure" else slice(1, nf - 1)
    d = drho[inner, 2, 2]
    if drive == "pressure":
        np.testing.assert_allclose(np.diff(d), -g_lat / CS2, rtol=1e-9)
        np.testing.assert_allclose(drho[:nb, 1, 1], drho[nb, 1, 1])        # open buffers
        np.testing.assert_allclose(drho[-nb:, 1, 1], drho[nb + nf - 1, 1, 1])
    else:
        assert np.ptp(d) < 1e-9 * g_lat / CS2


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


def test_warm_start_auto_is_on_from_the_measured_resolution():
    n = lbm_solver.WARM_FROM
    assert porosim.solver("lbm").warm_start is False           # the default (not measured to pay)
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
