"""Warm starts: the start state has the requested moments, and a warm-started run ends at
the cold run's permeability."""

import warnings

import numpy as np
import pytest

import porosim
from porosim.errors import ParameterError
from porosim_lbm._driver import FlowProblem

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


def test_warm_start_ends_at_the_cold_permeability():
    p = mpi_cases.packing("force")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cold = porosim.solver("lbm", resolution=16, tolerance=1e-7).run(p, ["flow"])
        warm = porosim.solver("lbm", resolution=16, tolerance=1e-7, warm_start=True).run(p, ["flow"])
    assert warm.attrs["warm_start_resolution"] == 8 and warm.attrs["warm_start_steps"] > 0
    assert cold.attrs["warm_start_resolution"] == 0
    assert float(warm["permeability"]) == pytest.approx(float(cold["permeability"]), rel=1e-5)


def test_warm_start_must_be_a_bool():
    with pytest.raises(ParameterError, match="warm_start='yes'"):
        porosim.solver("lbm", warm_start="yes")
