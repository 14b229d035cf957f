"""porosim.study in this process: datasets, references, resume, plots, specs, CLI."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim import study
from porosim.errors import ParameterError

KNOBS = {"n": [4, 16, 64], "rule": ["midpoint", "stratified"]}


def test_import_porosim_and_study_does_not_import_dask():
    code = ("import sys, porosim, porosim.study, porosim.cli; porosim.cli.build_parser(); "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_dataset_has_knob_and_seed_dims_outputs_wall_time_and_cf_attrs():
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=[0, 3], reference=math.pi, progress=False)
    assert ds["integral"].dims == ("n", "rule", "seed")
    assert list(ds["n"].values) == [4, 16, 64] and list(ds["seed"].values) == [0, 3]
    assert (ds["status"] == 1).all() and (ds["wall_time"] > 0).all()
    for name in ("integral", "wall_time", "error", "n", "seed"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
    assert ds["wall_time"].attrs["units"] == "s" and ds.attrs["Conventions"] == "CF-1.8"
    keys = ds["case_key"].values.ravel()
    assert len(set(keys)) == keys.size == 12
    # the midpoint rule is deterministic, the stratified one is not
    mid = ds["integral"].sel(rule="midpoint")
    assert (mid.sel(seed=0) == mid.sel(seed=3)).all()
    assert (ds["integral"].sel(rule="stratified", seed=0) != ds["integral"].sel(rule="stratified", seed=3)).all()


def test_error_against_an_analytic_reference_matches_the_midpoint_rule_error():
    ds = study.sweep(study.example_quadrature, {"n": [4, 8, 16, 32]}, reference=math.pi,
                     progress=False, finest=None, title="midpoint")
    ds = study.sweep(lambda n, seed: study.example_quadrature(n, seed, rule="midpoint"),
                     {"n": [4, 8, 16, 32]}, reference=math.pi, progress=False)
    err = ds["error"].sel(seed=0).values
    assert ds["error"].attrs["reference"].startswith("value")
    # midpoint rule of 4/(1+x^2): error ~ (f'(1)-f'(0)) / (24 n^2) = 2 / (24 n^2) (relative: / pi)
    expected = 2.0 / (24 * np.array([4, 8, 16, 32]) ** 2) / math.pi
    np.testing.assert_allclose(err, expected, rtol=0.02)
    # a callable reference of the knobs gives the same when it returns pi
    ds2 = study.sweep(study.example_quadrature, {"n": [4, 8]}, reference=lambda n: math.pi, progress=False)
    ds3 = study.sweep(study.example_quadrature, {"n": [4, 8]}, reference=math.pi, progress=False)
    np.testing.assert_array_equal(ds2["error"].values, ds3["error"].values)


def test_finest_reference_is_the_most_accurate_run_of_the_same_seed():
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=2, reference="finest", progress=False)
    assert ds["error"].attrs["reference_case"] == '{"n": 64}'  # string knob 'rule': each its own
    assert (ds["error"].sel(n=64) == 0).all()
    for rule in KNOBS["rule"]:
        for seed in (0, 1):
            x = ds["integral"].sel(rule=rule, seed=seed)
            np.testing.assert_allclose(ds["error"].sel(rule=rule, seed=seed),
                                       abs(x - x.sel(n=64)) / abs(x.sel(n=64)))
    # a step-like knob: the smallest value is the finest
    ds = study.sweep(lambda dt, seed: {"y": math.exp(dt)}, {"dt": [0.1, 0.01, 0.001]},
                     reference="finest", progress=False)
    assert ds["error"].attrs["reference_case"] == '{"dt": 0.001}'
    # the reference run is not offered as the fastest way to 1 %
    assert study.fastest(ds)[0]["value"] == 0.01


def test_summary_names_the_fastest_setting_per_curve():
    ds = study.sweep(study.example_quadrature, {"n": [2, 10, 1000]}, reference=math.pi,
                     progress=False)
    ds["wall_time"][:] = [[1.0], [2.0], [3.0]]   # fix the cost: n=2 is 4.6 % off, n=10 0.26 %
    item, = study.fastest(ds)
    assert item["value"] == 10 and item["wall_time"] == 2.0
    assert study.summary(ds).startswith("n=10 reaches 1 % fastest (2 s")
    assert "no setting reaches 0.0001 % (best n=1000" in study.summary(ds, target_error=1e-6)
    ds = study.sweep(study.example_quadrature, KNOBS, reference=math.pi, progress=False)
    lines = study.summary(ds).splitlines()
    assert lines[0].startswith("rule=midpoint: n=") and lines[1].startswith("rule=stratified: n=")
    assert lines[2].startswith("fastest overall:")


def test_plot_writes_a_png(tmp_path):
    ds = study.sweep(study.example_quadrature, KNOBS, seeds=2, reference=math.pi, progress=False)
    out = study.plot(ds, tmp_path / "curve.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    s = study.Study(study.example_quadrature, {"n": [4, 16]}, reference=math.pi)
    with pytest.raises(porosim.PorosimError):
        s.plot(tmp_path / "none.png")
    s.run(progress=False)
    assert s.plot(tmp_path / "s.png").exists() and "reaches" in s.summary()


@pytest.mark.parametrize("knobs, match", [
    ({}, "non-empty dict"),
    ([16, 24], "non-empty dict"),
    ({"n": 16}, "list of values"),
    ({"n": "16"}, "list of values"),
    ({"n": []}, "at least one value"),
    ({"n": [16, 16]}, "distinct"),
    ({"n": [16, "a"]}, "all numbers or all strings"),
    ({"n": [True, False]}, "all numbers or all strings"),
    ({"n": [1.0, float("nan")]}, "finite"),
    ({"seed": [1, 2]}, "knob name"),
    ({"error": [1, 2]}, "knob name"),
    ({"n": {"values": [1], "unit": "s"}}, "'values'"),
    ({"m": [1, 2]}, "takes no keyword"),
    ({"rule": ["midpoint"]}, "needs 'n'"),
])
def test_bad_knob_specs_raise_parameter_error(knobs, match):
    with pytest.raises(ParameterError, match=match):
        study.sweep(study.example_quadrature, knobs, progress=False)


@pytest.mark.parametrize("kwargs, match", [
    ({"seeds": []}, "seeds"), ({"seeds": [1, 1]}, "distinct"), ({"seeds": [-1]}, "seeds"),
    ({"seeds": 0}, "seeds"), ({"reference": "coarsest"}, "reference"),
    ({"reference": 0.0}, "absolute"), ({"finest": {"m": "max"}}, "not knobs"),
    ({"finest": {"n": 5}}, "one of"), ({"error": "squared"}, "error"),
    ({"target_error": -1}, "target_error"), ({"errors": "ignore"}, "errors"),
    ({"client": 3.5}, "client"),
])
def test_bad_study_options_raise_parameter_error(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        study.sweep(study.example_quadrature, {"n": [4, 16]}, progress=False, **kwargs)


def test_bad_case_specs_raise_parameter_error():
    with pytest.raises(ParameterError, match="module:attr"):
        study.sweep("rsa", {"n": [1]}, progress=False)
    with pytest.raises(ParameterError, match="cannot import"):
        study.sweep("porosim.study:nothing_here", {"n": [1]}, progress=False)
    with pytest.raises(ParameterError, match="exactly one of"):
        study.sweep({"function": "a:b", "solver": "lbm"}, {"n": [1]}, progress=False)
    with pytest.raises(ParameterError, match="a study output must be a number"):
        study.sweep(lambda n, seed: {"x": "text"}, {"n": [1]}, progress=False)
    # a knob value the case refuses when it runs is a failed setting, recorded with its message
    ds = study.sweep(study.example_quadrature, {"n": [4, 0]}, progress=False)
    assert list(ds["status"].values[:, 0]) == [1, -1]
    assert ds["message"].values[1, 0] == "ParameterError: n=0 is invalid: must be >= 1"


def _flaky(n, seed):
    if n == 3:
        raise RuntimeError("diverged")
    return {"x": float(n)}


def test_a_failed_case_is_recorded_not_fatal_unless_asked(tmp_path, caplog):
    ds = study.sweep(_flaky, {"n": [1, 2, 3]}, reference=1.0, progress=False)
    assert "case n=3, seed=0 failed: RuntimeError: diverged" in caplog.text
    assert list(ds["status"].values[:, 0]) == [1, 1, -1]
    assert ds["message"].values[2, 0] == "RuntimeError: diverged" and np.isnan(ds["x"].values[2, 0])
    assert "1 case(s) failed" in study.summary(ds)
    with pytest.raises(RuntimeError, match="diverged"):
        study.sweep(_flaky, {"n": [1, 2, 3]}, progress=False, errors="raise")
    ds = study.sweep(_flaky, {"n": [1, 2, 3]}, reference="finest", progress=False)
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
        study.sweep(_interruptible, knobs, seeds=[0, 1], path=path, progress=False)
    assert CALLS == [(1, 0), (2, 0)]
    saved = porosim.open_result(path)
    assert int((saved["status"] == 1).sum()) == 2 and saved.attrs["cases_finished"] == 2
    CALLS.clear()
    monkeypatch.setattr(sys.modules[__name__], "STOP_AT", None)
    ds = study.sweep(_interruptible, knobs, seeds=[0, 1], path=path, progress=False)
    assert sorted(CALLS) == sorted({(n, s) for n in knobs["n"] for s in (0, 1)} - {(1, 0), (2, 0)})
    assert (ds["status"] == 1).all()
    np.testing.assert_array_equal(ds["x"].values, np.add.outer(knobs["n"], [0.0, 0.5]))
    xr.testing.assert_identical(porosim.open_result(path)[["x", "status", "case_key"]],
                                ds[["x", "status", "case_key"]])
    CALLS.clear()  # everything finished: a third run computes nothing
    again = study.sweep(_interruptible, knobs, seeds=[0, 1], path=path, progress=False)
    assert CALLS == [] and (again["x"] == ds["x"]).all()
    # growing the grid computes only the new cases; resume=False recomputes all
    study.sweep(_interruptible, {"n": [1, 2, 3, 4, 5]}, seeds=[0, 1], path=path, progress=False)
    assert sorted(CALLS) == [(5, 0), (5, 1)]
    CALLS.clear()
    study.sweep(_interruptible, knobs, seeds=[0], path=path, progress=False, resume=False)
    assert len(CALLS) == 4


def test_checkpoint_interval_still_writes_every_case_at_the_end(tmp_path):
    ds = study.sweep(_flaky, {"n": [1, 2, 4]}, path=tmp_path / "c.nc", checkpoint=3600, progress=False)
    assert (porosim.open_result(tmp_path / "c.nc")["status"] == 1).all() and (ds["status"] == 1).all()
    with pytest.raises(ParameterError, match="checkpoint"):
        study.sweep(_flaky, {"n": [1]}, checkpoint=-1, progress=False)


def test_failed_cases_are_kept_on_resume_unless_retried(tmp_path):
    path = tmp_path / "f.nc"
    study.sweep(_flaky, {"n": [1, 3]}, path=path, progress=False)
    ds = study.sweep(_flaky, {"n": [1, 3]}, path=path, progress=False)
    assert list(ds["status"].values[:, 0]) == [1, -1]
    ds = study.sweep(_flaky, {"n": [1, 3]}, path=path, progress=False, retry_failed=True)
    assert list(ds["status"].values[:, 0]) == [1, -1]


def test_a_file_that_is_not_a_study_is_refused(tmp_path):
    path = tmp_path / "r.nc"
    porosim.write_result(xr.Dataset({"k": ((), 1.0)}), path)
    with pytest.raises(porosim.FileFormatError, match="not a study"):
        study.sweep(study.example_quadrature, {"n": [4]}, path=path, progress=False)


# --- packer and solver cases, with a tiny packer and solver registered at run time --------
class CubicPacker(porosim.Packer):
    """Spheres on a simple cubic lattice with centres ``spacing`` apart."""
    name = "study-cubic"

    def __init__(self, *, spacing: float = 1e-4) -> None:
        self.spacing = porosim.validate.check_positive("spacing", spacing)

    def _pack(self, domain, radii, rng, progress):
        lo, hi = domain.bounds
        axes = [np.arange(a + self.spacing / 2, b, self.spacing) for a, b in zip(lo, hi)]
        pos = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        r = np.minimum(radii.sample(len(pos), rng), 0.5 * self.spacing)
        return porosim.Packing(pos, r, domain)


class VoxelPorosity(porosim.Solver):
    """Porosity by counting voxel centres outside every sphere (error ~ 1 / resolution)."""
    name = "study-voxels"
    effects = {"porosity": ("porosity",)}

    def __init__(self, *, resolution: int = 16) -> None:
        self.resolution = porosim.validate.check_int("resolution", resolution, minimum=2)

    def _run(self, packing, effects, progress):
        lo, hi = packing.domain.bounds
        h = (hi - lo) / self.resolution
        axes = [lo[k] + h[k] * (np.arange(self.resolution) + 0.5) for k in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        from scipy.spatial import cKDTree
        d, i = cKDTree(packing.positions).query(pts)
        solid = d <= packing.radii[i]
        return xr.Dataset({"porosity": ((), 1.0 - solid.mean(), {"units": "1", "long_name": "porosity"})})


@pytest.fixture
def tiny_plugins():
    porosim.register("packers", "study-cubic", CubicPacker)
    porosim.register("solvers", "study-voxels", VoxelPorosity)
    yield
    porosim.registry.unregister("packers", "study-cubic")
    porosim.registry.unregister("solvers", "study-voxels")


BOX = {"name": "box", "lengths": [4e-4, 4e-4, 4e-4]}
RADII = {"name": "uniform", "low": 3e-5, "high": 4e-5}


def test_packer_case_sweeps_packer_parameters_and_reports_fidelity(tiny_plugins):
    case = study.PackerCase("study-cubic", BOX, RADII, outputs=("volume_fraction", "spheres", "ks_distance"))
    ds = study.sweep(case, {"spacing": [2e-4, 1e-4]}, seeds=2, progress=False)
    assert list(ds["spheres"].sel(seed=0).values) == [8, 64]
    assert (ds["volume_fraction"].sel(spacing=1e-4) > ds["volume_fraction"].sel(spacing=2e-4)).all()
    assert ((ds["ks_distance"] > 0) & (ds["ks_distance"] < 1)).all()
    assert ds["volume_fraction"].attrs["long_name"] == "solid volume fraction"
    # knobs may reach into the domain and radius tables; bad packer parameters fail up front
    ds = study.sweep(case, {"radii.high": [3.5e-5, 4e-5]}, progress=False)
    assert ds["volume_fraction"].dims == ("radii.high", "seed")
    with pytest.raises(ParameterError, match="spacing"):
        study.sweep(case, {"spacing": [1e-4, -1.0]}, progress=False)
    with pytest.raises(ParameterError, match="no parameter"):
        study.sweep(case, {"gap": [1e-4]}, progress=False)
    # domain and law given as objects work the same, and their keys are stable
    objects = study.PackerCase("study-cubic", porosim.domain("box", lengths=(4e-4,) * 3),
                               porosim.distribution("uniform", low=3e-5, high=4e-5), outputs=("spheres",))
    a = study.sweep(objects, {"spacing": [2e-4]}, progress=False)
    b = study.sweep(objects, {"spacing": [2e-4]}, progress=False)
    assert a["case_key"].item() == b["case_key"].item() and a["spheres"].item() == 8


def test_solver_case_converges_to_the_analytic_porosity(tiny_plugins):
    from porosim import Box
    L = 4e-4
    one = porosim.Packing([[L / 2] * 3], [L / 4], Box((L,) * 3))
    exact = 1 - (4 / 3) * math.pi * (L / 4) ** 3 / L ** 3
    case = study.SolverCase("study-voxels", one, outputs=("porosity",))
    ds = study.sweep(case, {"resolution": [8, 16, 32, 64]}, reference=exact, progress=False)
    err = ds["error"].sel(seed=0).values
    assert err[-1] < 0.01 and err[-1] < err[0]
    assert ds["porosity"].attrs["units"] == "1"
    with pytest.raises(study.CaseSpecError, match="not in the 'study-voxels' result"):
        study.sweep(study.SolverCase("study-voxels", one, outputs=("permeability",)),
                    {"resolution": [8, 16]}, progress=False)
    # packing packed per seed from a packer table, with a packing knob
    case = study.make_case({"solver": "study-voxels", "outputs": ["porosity"],
                            "packing": {"packer": "study-cubic", "domain": BOX, "radii": RADII}})
    ds = study.sweep(case, {"resolution": [16, 40], "packing.spacing": [2e-4, 1e-4]}, seeds=2,
                     reference="finest", progress=False)
    assert ds["error"].attrs["reference_case"] == '{"resolution": 40, "packing.spacing": 0.0001}'
    fine = ds["porosity"].sel(resolution=40)
    assert (fine.sel({"packing.spacing": 1e-4}) < fine.sel({"packing.spacing": 2e-4})).all()


STUDY_TOML = """
title = "midpoint rule against n"
[case]
function = "porosim.study:example_quadrature"
params = {rule = "midpoint"}
[knobs]
n = {values = [4, 16, 64], long_name = "cells"}
[study]
seeds = [0]
reference = 3.141592653589793
[run]
warmup = true
repeat = 2
[output]
path = "{path}"
"""


def test_porosim_sweep_command_runs_a_study_file_and_resumes(tmp_path, capsys):
    from porosim.cli import main
    toml = tmp_path / "quad.toml"
    toml.write_text(STUDY_TOML.replace("{path}", str(tmp_path / "quad.nc")))
    assert main(["sweep", str(toml), "-q"]) == 0
    out = capsys.readouterr().out
    assert "3 cases in this process" in out and "reaches 1 % fastest" in out
    ds = porosim.open_result(tmp_path / "quad.nc")
    assert (ds["status"] == 1).all() and ds["n"].attrs["long_name"] == "cells"
    assert (tmp_path / "quad.png").stat().st_size > 1000
    assert main(["sweep", str(toml), "-q"]) == 0  # all cases already finished
    out = capsys.readouterr().out
    assert "(3 already finished)" in out and "3 finished" in out
    plain_study = tmp_path / "plain.toml"  # no reference: a parameter study, response plot
    plain_study.write_text(STUDY_TOML.replace("reference = 3.141592653589793\n", "")
                           .replace("{path}", str(tmp_path / "plain.nc")))
    assert main(["sweep", str(plain_study), "-q"]) == 0
    assert "reaches" not in capsys.readouterr().out and (tmp_path / "plain.png").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(STUDY_TOML.replace("[knobs]\n", "[knobs]\nm = 3\n").replace("{path}", "x.nc"))
    assert main(["sweep", str(bad), "-q"]) == 2
    assert "list of values" in capsys.readouterr().err


def test_an_output_named_like_a_knob_is_stored_as_name_result(tmp_path):
    path = tmp_path / "clash.nc"
    ds = study.sweep(lambda n, seed: {"n": n + 0.25, "other": 1.0}, {"n": [1, 2]}, reference={"n": 2.0},
                     path=path, progress=False)
    assert list(ds["n_result"].values[:, 0]) == [1.25, 2.25] and list(ds["n"].values) == [1, 2]
    np.testing.assert_allclose(ds["error"].values[:, 0], [0.375, 0.125])
    assert ds["n_result"].attrs["porosim_study_output"] == "n"
    again = study.sweep(lambda n, seed: {"n": n + 0.25, "other": 1.0}, {"n": [1, 2]}, reference={"n": 2.0},
                        path=path, progress=False)
    np.testing.assert_array_equal(again["n_result"].values, ds["n_result"].values)


def test_a_reference_to_a_missing_output_stops_after_the_first_case(tmp_path):
    calls = []

    def f(n, seed):
        calls.append(n)
        return {"x": 1.0}

    with pytest.raises(ParameterError, match=r"\['y'\] are not among the case's outputs \['x'\]"):
        study.sweep(f, {"n": [1, 2, 3]}, reference={"y": 1.0}, path=tmp_path / "m.nc", progress=False)
    assert calls == [1]
    assert int((porosim.open_result(tmp_path / "m.nc")["status"] == 1).sum()) == 1


def test_repeat_keeps_the_first_outputs_and_the_shortest_time():
    calls = []

    def f(n, seed):
        calls.append(n)
        return {"x": float(len(calls)), "wall_time": 10.0 / len(calls)}

    ds = study.sweep(f, {"n": [1]}, repeat=3, progress=False)
    assert calls == [1, 1, 1] and ds["x"].item() == 1.0 and ds["wall_time"].item() == pytest.approx(10 / 3)
    with pytest.raises(ParameterError, match="repeat"):
        study.sweep(f, {"n": [1]}, repeat=0, progress=False)


def test_warmup_runs_the_first_case_once_unrecorded():
    calls = []

    def f(n, seed):
        calls.append(n)
        return {"x": float(n)}

    ds = study.sweep(f, {"n": [1, 2]}, warmup=True, progress=False)
    assert calls == [1, 1, 2] and list(ds["x"].values[:, 0]) == [1.0, 2.0]


PACKER_TOML = """
title = "cubic lattice: spheres against spacing"
[case]
packer = "study-cubic"
outputs = ["spheres", "volume_fraction"]
[case.domain]
name = "box"
lengths = ["400 um", "400 um", "400 um"]
[case.radii]
name = "uniform"
low = "30 um"
high = "40 um"
[knobs]
spacing = {values = ["200 um", "100 um"], units = "m"}
[study]
seeds = 2
"""

SOLVER_TOML = """
[case]
solver = "study-voxels"
outputs = ["porosity"]
[case.packing]
file = "bed.nc"
[knobs]
resolution = [8, 16]
[study]
reference = "finest"
"""


def test_study_files_with_packer_and_solver_cases(tiny_plugins, tmp_path):
    (tmp_path / "cubic.toml").write_text(PACKER_TOML)
    s, options = study.load(tmp_path / "cubic.toml")
    assert options == {"run": {}} and np.allclose(s.knobs[0].values, (2e-4, 1e-4)) and s.knobs[0].units == "m"
    ds = s.run(progress=False)
    assert list(ds["spheres"].sel(seed=0).values) == [8, 64] and ds.attrs["title"].startswith("cubic")
    porosim.Packing([[2e-4] * 3], [1e-4], porosim.domain("box", lengths=(4e-4,) * 3)).write(tmp_path / "bed.nc")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "vox.toml").write_text(SOLVER_TOML.replace("bed.nc", "../bed.nc"))
    s, _ = study.load(tmp_path / "sub" / "vox.toml")  # the packing file is found next to the study file
    ds = s.run(progress=False)
    assert (ds["status"] == 1).all() and float(ds["error"].sel(resolution=16, seed=0)) == 0.0
    with pytest.raises(porosim.SceneError, match=r"\[run\] has unknown key"):
        study.load(PACKER_TOML + "[run]\nrepeats = 2\n")
    with pytest.raises(porosim.SceneError, match="unknown table"):
        study.load("[case]\nfunction = 'a:b'\n[knobs]\nn = [1]\n[extra]\nx = 1\n")
    with pytest.raises(porosim.SceneError, match=r"needs a \[knobs\] table"):
        study.load("[case]\nfunction = 'porosim.study:example_quadrature'\n")


def _echo(seed, **knobs):
    return {"total": float(sum(v if not isinstance(v, str) else len(v) for v in knobs.values()) + seed)}


from hypothesis import given, settings, strategies as st  # noqa: E402

_values = st.one_of(st.lists(st.integers(-50, 50), min_size=1, max_size=3, unique=True),
                    st.lists(st.text("abc", min_size=1, max_size=3), min_size=1, max_size=3, unique=True))


@settings(max_examples=25, deadline=None)
@given(knobs=st.dictionaries(st.sampled_from(["a", "b", "c"]), _values, min_size=1, max_size=3),
       seeds=st.lists(st.integers(0, 9), min_size=1, max_size=3, unique=True))
def test_any_grid_gives_one_cell_per_case_with_its_own_key(knobs, seeds):
    ds = study.sweep(_echo, knobs, seeds=seeds, progress=False)
    assert ds["total"].dims == (*knobs, "seed")
    assert ds["total"].shape == (*(len(v) for v in knobs.values()), len(seeds))
    keys = ds["case_key"].values.ravel()
    assert len(set(keys)) == keys.size and (ds["status"] == 1).all()
    for idx in np.ndindex(ds["total"].shape):
        point = {k: ds[k].values[i].item() for k, i in zip(knobs, idx)}
        assert ds["total"].values[idx] == _echo(ds["seed"].values[idx[-1]].item(), **point)["total"]


def test_local_cluster_options_share_the_cores(monkeypatch):
    distributed = pytest.importorskip("distributed")
    seen = {}

    class FakeCluster:
        def __init__(self, **kwargs):
            seen.update(kwargs)

    class FakeClient:
        def __init__(self, cluster):
            self.cluster = cluster

    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    monkeypatch.setattr(distributed, "Client", FakeClient)
    from porosim.study._dask import _connect
    c, owned = _connect("local", 1)
    assert owned == [c.cluster] and seen["n_workers"] == 1 and seen["threads_per_worker"] == 1
    assert seen["env"]["NUMBA_NUM_THREADS"] == str(os.cpu_count() or 1)
    assert _connect(c, None) == (c, [])  # a client given is used as it is, and not closed


def test_plot_response_draws_an_output_against_the_first_knob(tmp_path):
    ds = study.sweep(study.example_quadrature, {"n": [4, 16, 64], "rule": ["midpoint", "stratified"]},
                     seeds=2, progress=False, title="no reference: a parameter study")
    out = study.plot_response(ds, "integral", tmp_path / "r.png", logx=True)
    assert out.read_bytes()[:4] == b"\x89PNG"
    by_rule = study.sweep(study.FunctionCase(study.example_quadrature, params={"n": 8}),
                          {"rule": ["midpoint", "stratified"]}, progress=False)
    fig = study.plot_response(by_rule)  # string knob on x, default output
    assert fig.axes[0].get_xticklabels()[0].get_text() == "midpoint"
    with pytest.raises(ParameterError, match="outputs are"):
        study.plot_response(ds, "permeability")
    with pytest.raises(ParameterError, match="no 'error'"):
        study.plot(ds)
