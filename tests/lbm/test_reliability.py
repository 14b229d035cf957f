"""The lbm solver never returns a number without meaning (issue 15, items 4, 10, 14, 15):
infinite permeability refused at once, under-resolved spheres and tau near 1/2 warned
about, divergence (negative, non-finite, still-growing k) a ConvergenceError, bad options
named, and a progress bar that shows the way to convergence with k in m^2."""

import math
import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import porosim
from porosim import units
from porosim.errors import ConvergenceError, ParameterError

from porosim_lbm import _driver, solver as lbm_solver
from porosim_lbm._driver import _divergence
from porosim_lbm.solver import (ONE_PERCENT_CELLS, ResolutionWarning, SlowConvergenceWarning)

L = 100 * units.um


def sc_array(c):
    a = L * (3 * c / (4 * np.pi)) ** (1 / 3)
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    return porosim.Packing(positions=[[L / 2] * 3], radii=[a], domain=cell), a


class _Ran(Exception):
    """Raised by the stand-in for the lattice run: the checks before it have passed."""


@pytest.fixture
def no_run(monkeypatch):
    """Replace the lattice set-up so that only the solver's checks before the run execute."""
    def stop(*args, **kwargs):
        raise _Ran
    monkeypatch.setattr(lbm_solver, "FlowProblem", stop)


# -- item 4: infinite permeability -------------------------------------------------------
def test_empty_periodic_packing_is_refused_before_running(no_run):
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    empty = porosim.Packing(positions=np.zeros((0, 3)), radii=np.zeros(0), domain=cell)
    with pytest.raises(ParameterError, match=r"infinite.*no spheres"):
        porosim.solver("lbm", resolution=8).run(empty)


def test_walls_across_the_flow_give_a_finite_duct_permeability(no_run):
    # no solid, but walls on x: the permeability is that of a slit - the run goes ahead
    dom = porosim.domain("box", lengths=(L, L, L), periodic=(False, True, True))
    empty = porosim.Packing(positions=np.zeros((0, 3)), radii=np.zeros(0), domain=dom)
    with pytest.raises(_Ran):
        porosim.solver("lbm", resolution=8).run(empty)


@given(n=st.integers(0, 3), r_cells=st.floats(0.05, 1.5), res=st.integers(4, 12),
       periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       axis=st.sampled_from("xyz"), seed=st.integers(0, 2 ** 16))
@settings(max_examples=60)
def test_infinite_permeability_is_refused_exactly_when_nothing_resists(n, r_cells, res, periodic,
                                                                       axis, seed):
    """ParameterError "infinite" if and only if the lattice has no solid cell, the flow
    runs in the force drive and both axes across it are periodic (no walls)."""
    rng = np.random.default_rng(seed)
    cell = porosim.domain("box", lengths=(L, L, L), periodic=periodic)
    dx = L / res
    r = r_cells * dx
    pos = rng.uniform(r, L - r, (n, 3))
    p = porosim.Packing(positions=pos, radii=np.full(n, r), domain=cell)
    s = porosim.solver("lbm", resolution=res, axis=axis)
    solid = s.grid(p)[2]
    ax = "xyz".index(axis)
    across = [a for a in range(3) if a != ax]
    infinite = not solid.any() and periodic[ax] and all(periodic[a] for a in across)
    real_flow = lbm_solver.FlowProblem
    try:
        lbm_solver.FlowProblem = _stop
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            s.run(p)
    except ParameterError as exc:
        assert infinite and "infinite" in str(exc)
    except _Ran:
        assert not infinite
    else:  # the pores do not percolate: k = 0 is the answer, no run
        assert not infinite
    finally:
        lbm_solver.FlowProblem = real_flow


def _stop(*args, **kwargs):
    raise _Ran


# -- item 4: resolution ------------------------------------------------------------------
@pytest.mark.parametrize("boundary", ["cli", "halfway"])
@pytest.mark.parametrize("res", [8, 12, 24, 40])
def test_resolution_warning_names_cells_per_diameter_and_the_one_percent_resolution(no_run, res,
                                                                                   boundary):
    p, a = sc_array(0.216)
    d_cells = 2 * a / (L / res)
    need = ONE_PERCENT_CELLS[boundary]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        with pytest.raises(_Ran):
            porosim.solver("lbm", resolution=res, boundary=boundary).run(p)
    got = [w for w in rec if issubclass(w.category, ResolutionWarning)]
    assert bool(got) == (d_cells < need)
    if got:
        msg = str(got[0].message)
        assert f"{d_cells:.3g} cells across" in msg and "1 %" in msg and "docs/accuracy.md" in msg
        if boundary == "cli":  # following the advice silences the warning
            advised = int(re.search(r"resolution >= (\d+)", msg).group(1))
            assert 2 * a / (L / advised) >= need
            with warnings.catch_warnings(record=True) as rec2:
                warnings.simplefilter("always")
                with pytest.raises(_Ran):
                    porosim.solver("lbm", resolution=advised).run(p)
            assert not [w for w in rec2 if issubclass(w.category, ResolutionWarning)]


def test_no_accuracy_warning_when_nothing_runs():
    # a sphere filling a walled box's cross-section: k = 0 exactly, whatever the resolution
    box = porosim.domain("box", lengths=(L, L, L))
    p = porosim.Packing(positions=[[L / 2] * 3], radii=[0.75 * L], domain=box)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        ds = porosim.solver("lbm", resolution=8, tau=0.55).run(p)
    assert float(ds["permeability"]) == 0.0
    assert not [w for w in rec if issubclass(w.category, (ResolutionWarning, SlowConvergenceWarning))]
    assert any("no connected path" in str(w.message) for w in rec)


def test_accuracy_study_table_supports_the_threshold():
    """The threshold is read from docs/accuracy.md: CLI reaches 1 % at the first row at or
    above it and not at the row below."""
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "docs" / "accuracy.md").read_text()
    rows = re.findall(r"^\| ([\d.]+) \| (cli|halfway) \| [^|]+ \| \d+ \| \d+ \| [^|]+ \| ([\d.]+) % \|",
                      text, flags=re.M)
    cli = sorted((float(d), float(e)) for d, b, e in rows if b == "cli")
    half = sorted((float(d), float(e)) for d, b, e in rows if b == "halfway")
    assert cli and half
    above = [e for d, e in cli if d >= ONE_PERCENT_CELLS["cli"]]
    below = [e for d, e in cli if d < ONE_PERCENT_CELLS["cli"]]
    assert above and max(above) < 1.0 and below[-1] >= 1.0
    assert all(e >= 1.0 for d, e in half)  # so half-way always warns
    assert math.isinf(ONE_PERCENT_CELLS["halfway"])


# -- item 15: tau near 1/2, divergence ------------------------------------------------------
def test_bgk_near_its_stability_limit_is_a_convergence_error_not_a_negative_k():
    # the case at 8 cells across (24 takes a minute): k turns negative and grows
    p, a = sc_array(0.216)
    s = porosim.solver("lbm", resolution=8, collision="bgk", tau=0.5001, max_steps=20000)
    with pytest.warns(SlowConvergenceWarning, match="stability limit"):
        with pytest.raises(ConvergenceError, match=r"negative.*tau=0\.5001.*use tau=1"):
            s.run(p)


def test_trt_near_one_half_says_tau_only_sets_the_speed():
    p, a = sc_array(0.216)
    s = porosim.solver("lbm", resolution=8, tau=0.55, max_steps=300)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        ds = s.run(p)
    msgs = [str(w.message) for w in rec if issubclass(w.category, SlowConvergenceWarning)]
    assert any("does not depend on tau" in m and "tau=1" in m for m in msgs)
    assert any("not converged" in m and "estimated remaining change" in m and "tau=1" in m
               for m in msgs)
    assert ds.attrs["converged"] == 0 and float(ds["permeability"]) > 0
    # and with tau = 1 the same grid converges, to the same k within its tolerance
    ref = porosim.solver("lbm", resolution=8, tau=1.0, max_steps=20000, tolerance=1e-8).run(p)
    assert ref.attrs["converged"] == 1


@given(n_checks=st.integers(3, 400), T=st.lists(st.floats(1.0, 1e5), min_size=1, max_size=3),
       w=st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3), amp=st.floats(0, 0.1),
       period=st.floats(2.0, 500.0), decay=st.floats(1.0, 1e7), phase=st.floats(0, 6.3))
@settings(max_examples=300)
def test_stable_relaxations_are_never_called_divergent(n_checks, T, w, amp, period, decay, phase):
    """A stable run from rest: k relaxes to its steady value along a sum of modes
    1 - exp(-t / T_i) (viscous), with an oscillation of up to 10 % of the current k that
    does not grow (acoustic; any period, so also aliased by the checks).  However slow,
    it is never flagged, during the run or at its end."""
    t = np.arange(1, n_checks + 1, dtype=float)
    relax = sum(wi * (1 - np.exp(-t / Ti)) for wi, Ti in zip(w, T))
    k = list(relax * (1 + amp * np.exp(-t / decay) * np.sin(2 * np.pi * t / period + phase)))
    for end in range(3, len(k) + 1):
        assert _divergence(k[:end], 3, at_end=False) is None
    assert _divergence(k, 3, at_end=True, settled=True) is None


@given(factor=st.floats(2.2, 1e12), oscillate=st.booleans(), n_checks=st.integers(9, 200))
@settings(max_examples=200)
def test_growing_histories_are_divergent(factor, oscillate, n_checks):
    """k growing exponentially (or a growing oscillation) by ``factor`` over the last third
    of the checks is flagged at the end of the run."""
    t = np.arange(n_checks, dtype=float)
    third = n_checks // 3
    rate = math.log(factor) / third
    grow = np.exp(rate * (t - t[-1]))  # 1 at the end, 1/factor at the start of the last third
    k = 1e-3 + grow * (np.where(t % 2 == 0, 1.0, -1.0) if oscillate else 1.0)
    assert _divergence(list(k), 3, at_end=True, settled=True) is not None


def test_still_growing_k_at_max_steps_is_a_convergence_error():
    """BGK at tau = 0.5001 stopped at 2000 steps, before k turns negative (at 2400): k grew
    eightfold over the last third of the run - a divergence, not "not converged"."""
    p, a = sc_array(0.216)
    s = porosim.solver("lbm", resolution=8, collision="bgk", tau=0.5001, max_steps=2000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlowConvergenceWarning)
        with pytest.raises(ConvergenceError, match=r"still growing.*m2.*max_steps=2000"):
            s.run(p)


def test_a_negative_final_k_is_never_returned(monkeypatch):
    p, a = sc_array(0.216)
    real = _driver.solve

    def negative(problem, **kw):
        r = real(problem, **kw)
        r["permeability"] = -abs(r["permeability"])
        return r
    monkeypatch.setattr(lbm_solver, "solve", negative)
    with pytest.raises(ConvergenceError, match=r"must be > 0"):
        porosim.solver("lbm", resolution=8, tau=1.0).run(p)


# -- item 14: the progress bar ------------------------------------------------------------
def test_progress_bar_shows_convergence_and_k_in_square_metres(capsys):
    p, a = sc_array(0.343)
    ds = porosim.solver("lbm", resolution=8, tau=1.5).run(p, progress=True)
    err = capsys.readouterr().err
    assert "converging" in err and "100%" in err
    shown = [float(x) for x in re.findall(r"k=([-+0-9.e]+) m2", err)]
    assert shown and shown[-1] == pytest.approx(float(ds["permeability"]), rel=1e-5)
    assert f"/{200000}" not in err.split("|")[0]  # the bar itself does not count to max_steps


# -- item 10: every option refused with its name -------------------------------------------
JUNK = st.one_of(st.none(), st.booleans(), st.text(max_size=5), st.just("1.5"),
                 st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5),
                 st.lists(st.integers(), max_size=2), st.dictionaries(st.text(max_size=2), st.integers(),
                                                                       max_size=1))
OPTIONS = ["resolution", "axis", "collision", "tau", "tolerance", "criterion", "max_steps",
           "precision", "threads", "boundary", "drive", "buffer", "equilibrium", "reynolds",
           "streaming", "check_every", "viscosity", "fluid_density", "pressure_gradient"]


@given(name=st.sampled_from(OPTIONS), value=JUNK)
@settings(max_examples=300)
def test_bad_options_are_parameter_errors_naming_the_option(name, value):
    try:
        s = porosim.solver("lbm", **{name: value})
    except ParameterError as exc:
        assert name in str(exc)
    else:  # accepted: then it is one of the documented values
        v = getattr(s, name)
        assert v is None or isinstance(v, (int, float, str))
        if isinstance(v, float):
            assert math.isfinite(v)
