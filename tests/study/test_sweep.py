"""porosim.study in this process: datasets, references, resume, plots, built-in cases, CLI."""

import functools
import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings, strategies as st

import porosim
from porosim import study
from porosim.errors import ParameterError

KNOBS = {"n": [4, 16, 64], "rule": ["midpoint", "stratified"]}
midpoint = functools.partial(study.example_quadrature, rule="midpoint")


def test_import_porosim_and_study_does_not_import_dask():
    code = ("import sys, porosim, porosim.study, porosim.cli; porosim.cli.build_parser(); "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_dataset_has_knob_and_seed_dims_outputs_wall_time_and_cf_attrs():
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=[0, 3], reference=math.pi)
    assert ds["integral"].dims == ("n", "rule", "seed")
    assert list(ds["n"].values) == [4, 16, 64] and list(ds["seed"].values) == [0, 3]
    assert (ds["status"] == 1).all() and (ds["wall_time"] > 0).all()
    for name in ("integral", "wall_time", "error", "n", "seed"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
    assert ds["wall_time"].attrs["units"] == "s" and ds.attrs["Conventions"] == "CF-1.8"
    keys = ds["case_key"].values.ravel()
    assert len(set(keys)) == keys.size == 12
    mid = ds["integral"].sel(rule="midpoint")  # deterministic; the stratified rule is not
    assert (mid.sel(seed=0) == mid.sel(seed=3)).all()
    assert (ds["integral"].sel(rule="stratified", seed=0) != ds["integral"].sel(rule="stratified", seed=3)).all()


def test_error_against_a_value_is_the_midpoint_rule_error():
    ds = study.sweep(midpoint, {"n": [4, 8, 16, 32]}, reference=math.pi)
    assert ds["error"].attrs["reference"] == f"value {math.pi!r}" and ds.attrs["target"] == "integral"
    # midpoint rule of 4/(1+x^2): error ~ (f'(1) - f'(0)) / (24 n^2) = 2 / (24 n^2), relative: / pi
    expected = 2.0 / (24 * np.array([4, 8, 16, 32]) ** 2) / math.pi
    np.testing.assert_allclose(ds["error"].sel(seed=0).values, expected, rtol=0.02)
    # a function of the knobs, or a DataArray, give the same errors when they give pi
    by_function = study.sweep(midpoint, {"n": [4, 8]}, reference=lambda n: math.pi)
    by_array = study.sweep(midpoint, {"n": [4, 8]}, reference=xr.DataArray(math.pi))
    np.testing.assert_array_equal(by_function["error"].values, ds["error"].values[:2])
    np.testing.assert_array_equal(by_array["error"].values, ds["error"].values[:2])
    absolute = study.sweep(midpoint, {"n": [4, 8]}, reference=math.pi, error="absolute")
    np.testing.assert_allclose(absolute["error"].values, ds["error"].values[:2] * math.pi)


def test_the_user_names_the_finest_setting_and_it_is_the_reference_of_each_seed():
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=2, reference={"n": 64})
    assert ds["error"].attrs["reference_case"] == '{"n": 64}'
    assert (ds["error"].sel(n=64) == 0).all()
    for rule in KNOBS["rule"]:  # a knob the reference does not name: each value its own reference
        for seed in (0, 1):
            x = ds["integral"].sel(rule=rule, seed=seed)
            np.testing.assert_allclose(ds["error"].sel(rule=rule, seed=seed), abs(x - x.sel(n=64)) / abs(x.sel(n=64)))
    # a step knob: the user says the smallest value is the finest, and nothing is guessed from names
    ds = study.sweep(lambda dt, seed: {"y": math.exp(dt)}, {"dt": [0.1, 0.01, 0.001]}, reference={"dt": 0.001})
    assert ds["error"].attrs["reference_case"] == '{"dt": 0.001}'
    assert study.fastest(ds)[0]["value"] == 0.01  # the reference run itself is not offered
    coarse = study.sweep(lambda dt, seed: {"y": math.exp(dt)}, {"dt": [0.1, 0.01, 0.001]}, reference={"dt": 0.1})
    assert float(coarse["error"].sel(dt=0.1, seed=0)) == 0 and float(coarse["error"].sel(dt=0.001, seed=0)) > 0.09


def test_summary_names_the_fastest_setting_per_curve():
    ds = study.sweep(study.example_quadrature, {"n": [2, 10, 1000]}, reference=math.pi)
    ds["wall_time"][:] = [[1.0], [2.0], [3.0]]   # fix the cost: n=2 is 4.6 % off, n=10 0.52 %
    item, = study.fastest(ds)
    assert item["value"] == 10 and item["wall_time"] == 2.0 and item["best"][0] == 1000
    assert study.summary(ds).startswith("n=10 reaches 1 % fastest (2 s")
    assert "no setting reaches 0.0001 % (best n=1000" in study.summary(ds, target_error=1e-6)
    lines = study.summary(study.sweep(study.example_quadrature, KNOBS, reference=math.pi)).splitlines()
    assert lines[0].startswith("rule=midpoint: n=") and lines[1].startswith("rule=stratified: n=")
    assert lines[2].startswith("fastest overall:")


def test_the_cost_plot_writes_a_png_and_needs_an_error(tmp_path):
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=2, reference=math.pi, title="quadrature")
    out = study.plot(ds, tmp_path / "curve.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    ax = study.plot(ds).axes[0]
    legend = [t.get_text() for t in ax.get_legend().texts]
    assert legend[0].startswith("rule=midpoint: n=") and legend[1].startswith("rule=stratified: n=")
    assert "reaches 1 % fastest" in legend[0] and legend[2] == "target 1 %"
    assert ax.get_xscale() == ax.get_yscale() == "log" and ax.get_title().startswith("quadrature")
    with pytest.raises(ParameterError, match="no 'error'"):
        study.plot(study.sweep(study.example_quadrature, KNOBS))   # no reference: nothing to plot


@pytest.mark.parametrize("knobs, match", [
    ({}, "non-empty dict"), ([16, 24], "non-empty dict"), ({"n": 16}, "list of distinct values"),
    ({"n": "16"}, "list of distinct values"), ({"n": []}, "non-empty list"), ({"n": [16, 16]}, "distinct"),
    ({"n": [16, "a"]}, "all finite numbers or all strings"), ({"n": [True, False]}, "all finite numbers"),
    ({"n": [1.0, float("nan")]}, "finite"), ({"seed": [1, 2]}, "knob name"), ({"error": [1, 2]}, "knob name"),
    ({"n": {"values": [1], "unit": "s"}}, "'values'"), ({"m": [1, 2]}, "missing a required argument: 'n'"),
    ({"n": [1], "m": [1, 2]}, "unexpected keyword argument 'm'"),
])
def test_bad_knobs_raise_parameter_error(knobs, match):
    with pytest.raises(ParameterError, match=match):
        study.sweep(study.example_quadrature, knobs)


@pytest.mark.parametrize("kwargs, match", [
    ({"seeds": []}, "seeds"), ({"seeds": [1, 1]}, "distinct"), ({"seeds": [-1]}, "seeds"), ({"seeds": 0}, "seeds=0"),
    ({"reference": "finest"}, "naming the finest setting"), ({"reference": {"n": 5}}, r"among \{'n'"),
    ({"reference": {"m": 4}}, "finest setting among"), ({"reference": 0.0}, "absolute"), ({"error": "squared"}, "error"),
    ({"target_error": -1}, "target_error"), ({"errors": "ignore"}, "errors"), ({"client": 3.5}, "client"),
    ({"repeat": 0}, "repeat"),
])
def test_bad_sweep_options_raise_parameter_error(kwargs, match):
    pytest.importorskip("distributed") if "client" in kwargs else None
    with pytest.raises(ParameterError, match=match):
        study.sweep(study.example_quadrature, {"n": [4, 16]}, **kwargs)


def test_a_parameter_error_in_a_case_is_recorded_but_one_in_the_sweep_raises():
    ds = study.sweep(study.example_quadrature, {"n": [4, 0]})   # n=0: the case raises ParameterError
    assert list(ds["status"].values[:, 0]) == [1, -1] and ds.attrs["cases_failed"] == 1
    assert ds["message"].values[1, 0] == "ParameterError: n=0 is invalid: must be >= 1"
    with pytest.raises(ParameterError, match="n=0"):
        study.sweep(study.example_quadrature, {"n": [4, 0]}, errors="raise")
    with pytest.raises(ParameterError, match="must be a number"):
        study.sweep(lambda n, seed: {"x": "text"}, {"n": [1]})
    with pytest.raises(ParameterError, match="output 'status'"):
        study.sweep(lambda n, seed: {"status": 1.0}, {"n": [1]})
    with pytest.raises(ParameterError, match="callable"):
        study.sweep("porosim.study:example_quadrature", {"n": [1]})
    ds = study.sweep(lambda n, seed: {"k": (2.0 * n, "m2"), "z": (1.0, "K", "zed")}, {"n": [1]})
    assert ds["k"].attrs == {"units": "m2", "long_name": "k", "porosim_study_output": "k"}
    assert ds["z"].attrs["long_name"] == "zed" and ds["k"].item() == 2.0


def _flaky(n, seed):
    if n == 3:
        raise RuntimeError("diverged")
    return {"x": float(n)}


def test_a_failed_case_is_recorded_not_fatal_unless_asked(tmp_path, caplog):
    ds = study.sweep(_flaky, {"n": [1, 2, 3]}, reference=1.0)
    assert "case n=3, seed=0 failed: RuntimeError: diverged" in caplog.text
    assert list(ds["status"].values[:, 0]) == [1, 1, -1]
    assert ds["message"].values[2, 0] == "RuntimeError: diverged" and np.isnan(ds["x"].values[2, 0])
    assert "1 case(s) failed" in study.summary(ds)
    with pytest.raises(RuntimeError, match="diverged"):
        study.sweep(_flaky, {"n": [1, 2, 3]}, errors="raise")
    ds = study.sweep(_flaky, {"n": [1, 2, 3]}, reference={"n": 3})
    assert np.isnan(ds["error"].values).all()
    assert "the reference run (n=3) did not finish" in study.summary(ds)


CALLS = []
STOP_AT = None


def _interruptible(n, seed):
    if n == STOP_AT:
        raise KeyboardInterrupt
    CALLS.append((n, seed))
    return {"x": n + 0.5 * seed}


def test_resume_after_interruption_recomputes_nothing_finished(tmp_path, monkeypatch):
    path = tmp_path / "sweep.nc"
    knobs = {"n": [1, 2, 3, 4]}
    CALLS.clear()
    monkeypatch.setattr(sys.modules[__name__], "STOP_AT", 3)
    with pytest.raises(KeyboardInterrupt):
        study.sweep(_interruptible, knobs, seeds=[0, 1], path=path)
    assert CALLS == [(1, 0), (2, 0)]
    saved = porosim.open_result(path)
    assert int((saved["status"] == 1).sum()) == 2 and saved.attrs["cases_finished"] == 2
    CALLS.clear()
    monkeypatch.setattr(sys.modules[__name__], "STOP_AT", None)
    ds = study.sweep(_interruptible, knobs, seeds=[0, 1], path=path)
    assert sorted(CALLS) == sorted({(n, s) for n in knobs["n"] for s in (0, 1)} - {(1, 0), (2, 0)})
    assert (ds["status"] == 1).all() and ds.attrs["cases_reused"] == 2
    np.testing.assert_array_equal(ds["x"].values, np.add.outer(knobs["n"], [0.0, 0.5]))
    saved = porosim.open_result(path)
    xr.testing.assert_equal(saved[["x", "status", "case_key"]], ds[["x", "status", "case_key"]])
    assert saved["x"].attrs == ds["x"].attrs and saved.attrs["porosim_study"] == ds.attrs["porosim_study"]
    CALLS.clear()  # everything finished: a third run computes nothing
    again = study.sweep(_interruptible, knobs, seeds=[0, 1], path=path)
    assert CALLS == [] and (again["x"] == ds["x"]).all() and again.attrs["cases_reused"] == 8
    # a grown grid computes only the new cases; resume=False recomputes all
    grown = study.sweep(_interruptible, {"n": [1, 2, 3, 4, 5]}, seeds=[0, 1], path=path)
    assert sorted(CALLS) == [(5, 0), (5, 1)] and grown.attrs["cases_reused"] == 8 and (grown["status"] == 1).all()
    CALLS.clear()
    assert study.sweep(_interruptible, knobs, seeds=[0], path=path, resume=False).attrs["cases_reused"] == 0
    assert len(CALLS) == 4


def test_resume_keys_change_with_the_case_and_the_porosim_version(tmp_path, monkeypatch):
    path = tmp_path / "v.nc"
    first = study.sweep(midpoint, {"n": [4, 8]}, path=path)
    assert study.sweep(midpoint, {"n": [4, 8]}, path=path).attrs["cases_reused"] == 2
    other = functools.partial(study.example_quadrature, rule="stratified")
    assert study.sweep(other, {"n": [4, 8]}, path=path).attrs["cases_reused"] == 0
    monkeypatch.setattr(porosim, "__version__", "99.0")
    bumped = study.sweep(midpoint, {"n": [4, 8]}, path=path)
    assert bumped.attrs["cases_reused"] == 0 and bumped.attrs["source"] == "porosim 99.0"
    assert not set(bumped["case_key"].values.ravel()) & set(first["case_key"].values.ravel())


def test_callables_that_cannot_be_told_apart_are_refused_with_a_path(tmp_path):
    def local(n, seed):
        return float(n)

    for case in (lambda n, seed: float(n), local, functools.partial(local)):
        with pytest.raises(ParameterError, match="cannot be told apart"):
            study.sweep(case, {"n": [1]}, path=tmp_path / "l.nc")
    assert not (tmp_path / "l.nc").exists()
    ds = study.sweep(lambda n, seed: float(n), {"n": [1, 2]})  # without a file there is nothing to confuse
    assert list(ds["value"].values[:, 0]) == [1.0, 2.0]


def test_failed_cases_are_kept_on_resume_unless_retried(tmp_path):
    path = tmp_path / "f.nc"
    first = study.sweep(_flaky, {"n": [1, 3]}, path=path)
    assert first.attrs["cases_failed"] == 1 and first.attrs["cases_reused"] == 0
    kept = study.sweep(_flaky, {"n": [1, 3]}, path=path)
    assert list(kept["status"].values[:, 0]) == [1, -1] and kept.attrs["cases_reused"] == 2
    retried = study.sweep(_flaky, {"n": [1, 3]}, path=path, retry_failed=True)
    assert list(retried["status"].values[:, 0]) == [1, -1] and retried.attrs["cases_reused"] == 1


def test_a_file_that_is_not_a_study_is_refused(tmp_path):
    path = tmp_path / "r.nc"
    porosim.write_result(xr.Dataset({"k": ((), 1.0)}), path)
    with pytest.raises(porosim.FileFormatError, match="not a study"):
        study.sweep(study.example_quadrature, {"n": [4]}, path=path)


def _clash(n, seed):
    return {"n": n + 0.25, "other": 1.0}


def test_an_output_named_like_a_knob_is_stored_as_name_result(tmp_path):
    path = tmp_path / "clash.nc"
    ds = study.sweep(_clash, {"n": [1, 2]}, reference=2.0, target="n", path=path)
    assert list(ds["n_result"].values[:, 0]) == [1.25, 2.25] and list(ds["n"].values) == [1, 2]
    np.testing.assert_allclose(ds["error"].values[:, 0], [0.375, 0.125])
    assert ds["n_result"].attrs["porosim_study_output"] == "n"
    again = study.sweep(_clash, {"n": [1, 2]}, reference=2.0, target="n", path=path)
    assert again.attrs["cases_reused"] == 2
    np.testing.assert_array_equal(again["n_result"].values, ds["n_result"].values)


def test_a_target_the_case_does_not_return_stops_after_the_first_case():
    calls = []

    def f(n, seed):
        calls.append(n)
        return {"x": 1.0}

    with pytest.raises(ParameterError, match=r"target='y' is invalid: the case's outputs are \['x'\]"):
        study.sweep(f, {"n": [1, 2, 3]}, reference=1.0, target="y")
    assert calls == [1]


def test_repeat_keeps_the_first_outputs_and_the_shortest_time_and_warmup_is_unrecorded():
    calls = []

    def f(n, seed):
        calls.append(n)
        return {"x": float(len(calls)), "wall_time": 10.0 / len(calls)}

    ds = study.sweep(f, {"n": [1]}, repeat=3)
    assert calls == [1, 1, 1] and ds["x"].item() == 1.0 and ds["wall_time"].item() == pytest.approx(10 / 3)
    calls.clear()
    ds = study.sweep(f, {"n": [1, 2]}, warmup=True)
    assert calls == [1, 1, 2] and list(ds["x"].values[:, 0]) == [2.0, 3.0]


def _echo(seed, **knobs):
    return {"total": float(sum(v if not isinstance(v, str) else len(v) for v in knobs.values()) + seed)}


_values = st.one_of(st.lists(st.integers(-50, 50), min_size=1, max_size=3, unique=True),
                    st.lists(st.text("abc", min_size=1, max_size=3), min_size=1, max_size=3, unique=True))


@settings(max_examples=25)
@given(knobs=st.dictionaries(st.sampled_from(["a", "b", "c"]), _values, min_size=1, max_size=3),
       seeds=st.lists(st.integers(0, 9), min_size=1, max_size=3, unique=True))
def test_any_grid_gives_one_cell_per_case_with_its_own_key(knobs, seeds):
    ds = study.sweep(_echo, knobs, seeds=seeds)
    assert ds["total"].dims == (*knobs, "seed")
    assert ds["total"].shape == (*(len(v) for v in knobs.values()), len(seeds))
    keys = ds["case_key"].values.ravel()
    assert len(set(keys)) == keys.size and (ds["status"] == 1).all()
    for idx in np.ndindex(ds["total"].shape):
        point = {k: ds[k].values[i].item() for k, i in zip(knobs, idx)}
        assert ds["total"].values[idx] == _echo(ds["seed"].values[idx[-1]].item(), **point)["total"]


def test_the_cost_plot_of_errors_that_are_all_zero_says_so(tmp_path):
    ds = study.sweep(lambda n, seed: {"x": 1.0}, {"n": [1, 2, 3]}, reference={"n": 3})  # every error is 0
    ds["wall_time"][:] = [[1.0], [2.0], [3.0]]  # measured times of ~1e-5 s would decide by noise
    assert (ds["error"] == 0).all() and study.summary(ds).startswith("n=1 reaches 1 % fastest")
    ax = study.plot(ds).axes[0]
    assert ax.get_xscale() == "linear" and "no finished case with an error above 0" in [t.get_text() for t in ax.texts]
    assert study.plot(ds, tmp_path / "zero.png").stat().st_size > 1000
