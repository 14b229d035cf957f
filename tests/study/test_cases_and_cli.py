"""porosim.study's built-in cases (a packer, a solver) and study files with `porosim sweep`,
on a tiny packer and solver registered at run time."""

import math

import numpy as np
import pytest
import xarray as xr
from scipy.spatial import cKDTree

import porosim
from porosim import study
from porosim.errors import ParameterError


class CubicPacker(porosim.Packer):
    """Spheres on a simple cubic lattice with centres ``spacing`` apart."""
    name = "study-cubic"

    def __init__(self, *, spacing: float = 1e-4) -> None:
        self.spacing = porosim.validate.check_positive("spacing", spacing)

    def _pack(self, domain, radii, rng, progress):
        lo, hi = domain.bounds
        axes = [np.arange(a + self.spacing / 2, b, self.spacing) for a, b in zip(lo, hi)]
        pos = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return porosim.Packing(pos, np.minimum(radii.sample(len(pos), rng), 0.5 * self.spacing), domain)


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
        d, i = cKDTree(packing.positions).query(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3))
        return xr.Dataset({"porosity": ((), 1.0 - (d <= packing.radii[i]).mean(), {"units": "1", "long_name": "porosity"})})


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
    case = study.PackerCase("study-cubic", BOX, RADII, outputs=("volume_fraction", "spheres", "ks_distance", "coordination"))
    ds = study.sweep(case, {"spacing": [2e-4, 1e-4]}, seeds=2)
    assert list(ds["spheres"].sel(seed=0).values) == [8, 64] and (ds["coordination"] == 0).all()
    assert (ds["volume_fraction"].sel(spacing=1e-4) > ds["volume_fraction"].sel(spacing=2e-4)).all()
    assert ((ds["ks_distance"] > 0) & (ds["ks_distance"] < 1)).all()
    assert ds["volume_fraction"].attrs["long_name"] == "solid volume fraction"
    with pytest.raises(ParameterError, match="spacing"):   # bad packer parameters fail before any case runs
        study.sweep(case, {"spacing": [1e-4, -1.0]})
    with pytest.raises(ParameterError, match="no parameter"):
        study.sweep(case, {"gap": [1e-4]})
    with pytest.raises(ParameterError, match="needs a 'name'"):
        study.sweep(study.PackerCase("study-cubic", {"lengths": [1e-4] * 3}, RADII), {"spacing": [1e-4]})
    unknown = study.sweep(study.PackerCase("study-cubic", BOX, RADII, outputs=("nothing",)), {"spacing": [2e-4]})
    assert "output 'nothing' is invalid for a packer case" in unknown["message"].item()  # recorded, not raised
    # domain and law given as objects work the same, and their keys are stable between calls
    objects = study.PackerCase("study-cubic", porosim.domain("box", lengths=(4e-4,) * 3),
                               porosim.distribution("uniform", low=3e-5, high=4e-5), outputs=("spheres",))
    a, b = (study.sweep(objects, {"spacing": [2e-4]}) for _ in range(2))
    assert a["case_key"].item() == b["case_key"].item() and a["spheres"].item() == 8


def test_solver_case_converges_to_the_analytic_porosity(tiny_plugins, tmp_path):
    L = 4e-4
    one = porosim.Packing([[L / 2] * 3], [L / 4], porosim.domain("box", lengths=(L,) * 3))
    exact = 1 - (4 / 3) * math.pi * (L / 4) ** 3 / L ** 3
    ds = study.sweep(study.SolverCase("study-voxels", one, outputs=("porosity",)),
                     {"resolution": [8, 16, 32, 64]}, reference=exact)
    err = ds["error"].sel(seed=0).values
    assert err[-1] < 0.01 and err[-1] < err[0] and ds["porosity"].attrs["units"] == "1"
    one.write(tmp_path / "bed.nc")   # a file is read for each case; the result is the same
    from_file = study.sweep(study.SolverCase("study-voxels", str(tmp_path / "bed.nc")), {"resolution": [8, 64]},
                            reference=exact, path=tmp_path / "s.nc")
    np.testing.assert_array_equal(from_file["error"].values[:, 0], err[[0, 3]])
    missing = study.sweep(study.SolverCase("study-voxels", one, outputs=("permeability",)), {"resolution": [8]})
    assert "output 'permeability' is not a 0-d variable" in missing["message"].item()
    with pytest.raises(ParameterError, match="resolution"):
        study.sweep(study.SolverCase("study-voxels", one), {"resolution": [8, 1]})
    with pytest.raises(ParameterError, match="no parameter 'spacing'"):
        study.sweep(study.SolverCase("study-voxels", one), {"spacing": [1e-4]})
    # the packing packed for each seed by a PackerCase: its radii differ from seed to seed
    case = study.SolverCase("study-voxels", study.PackerCase("study-cubic", BOX, RADII, params={"spacing": 1e-4}))
    ds = study.sweep(case, {"resolution": [16, 40]}, seeds=2, reference={"resolution": 40})
    assert ds["error"].attrs["reference_case"] == '{"resolution": 40}' and (ds["error"].sel(resolution=40) == 0).all()
    fine = ds["porosity"].sel(resolution=40)
    assert fine.sel(seed=0) != fine.sel(seed=1) and (ds["error"].sel(resolution=16) > 0).all()


STUDY_TOML = """
title = "midpoint rule against n"
[case]
function = "porosim.study:example_quadrature"
params = {rule = "midpoint"}
[knobs]
n = {values = [4, 16, 64], long_name = "cells"}
[sweep]
seeds = [0]
reference = 3.141592653589793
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
    assert "in this process" in out and "3 of 3 cases finished (0 from" in out and "reaches 1 % fastest" in out
    ds = porosim.open_result(tmp_path / "quad.nc")
    assert (ds["status"] == 1).all() and ds["n"].attrs["long_name"] == "cells" and ds.attrs["title"].startswith("midpoint")
    assert float(ds["error"].sel(n=64, seed=0)) == pytest.approx(2 / (24 * 64 ** 2) / math.pi, rel=0.02)
    assert (tmp_path / "quad.png").stat().st_size > 1000
    assert main(["sweep", str(toml), "-q"]) == 0  # all cases already finished
    assert "3 of 3 cases finished (3 from the results file)" in capsys.readouterr().out
    plain_study = tmp_path / "plain.toml"  # no reference: a parameter study, response plot
    plain_study.write_text(STUDY_TOML.replace("reference = 3.141592653589793\n", "")
                           .replace("{path}", str(tmp_path / "plain.nc")))
    assert main(["sweep", str(plain_study), "-q"]) == 0
    assert "reaches" not in capsys.readouterr().out and (tmp_path / "plain.png").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(STUDY_TOML.replace("[knobs]\n", "[knobs]\nm = 3\n").replace("{path}", "x.nc"))
    assert main(["sweep", str(bad), "-q"]) == 2
    assert "list of distinct values" in capsys.readouterr().err


PACKER_TOML = """
title = "cubic lattice: spheres against spacing"
[case]
packer = "study-cubic"
outputs = ["spheres", "volume_fraction"]
domain = {name = "box", lengths = ["400 um", "400 um", "400 um"]}
radii = {name = "uniform", low = "30 um", high = "40 um"}
[knobs]
spacing = {values = ["200 um", "100 um"], units = "m"}
[sweep]
seeds = 2
"""

SOLVER_TOML = """
[case]
solver = "study-voxels"
outputs = ["porosity"]
packing = {file = "bed.nc"}
[knobs]
resolution = [8, 16]
[sweep]
reference = {resolution = 16}
"""


def test_study_files_with_packer_and_solver_cases(tiny_plugins, tmp_path):
    kwargs, output = study.load(PACKER_TOML)
    assert output == {} and kwargs["seeds"] == 2 and np.allclose(kwargs["knobs"]["spacing"]["values"], (2e-4, 1e-4))
    ds = study.sweep(**kwargs)
    assert list(ds["spheres"].sel(seed=0).values) == [8, 64] and ds.attrs["title"].startswith("cubic")
    assert ds["spacing"].attrs["units"] == "m"
    porosim.Packing([[2e-4] * 3], [1e-4], porosim.domain("box", lengths=(4e-4,) * 3)).write(tmp_path / "bed.nc")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "vox.toml").write_text(SOLVER_TOML.replace("bed.nc", "../bed.nc"))
    kwargs, _ = study.load(tmp_path / "sub" / "vox.toml")  # the packing file is found beside the study file
    ds = study.sweep(**kwargs)
    assert (ds["status"] == 1).all() and float(ds["error"].sel(resolution=16, seed=0)) == 0.0
    with pytest.raises(porosim.SceneError, match=r"\[sweep\] has unknown key.*'repeats'"):
        study.load(PACKER_TOML + "repeats = 2\n")
    with pytest.raises(porosim.SceneError, match=r"study file has unknown key\(s\) \[.extra.\]"):
        study.load("[case]\nfunction = 'a:b'\n[knobs]\nn = [1]\n[extra]\nx = 1\n")
    with pytest.raises(porosim.SceneError, match=r"lacks \[case\] or \[knobs\]"):
        study.load("[case]\nfunction = 'porosim.study:example_quadrature'\n")
    with pytest.raises(porosim.SceneError, match="exactly one of"):
        study.load("[case]\nfunction = 'a:b'\nsolver = 'lbm'\n[knobs]\nn = [1]\n")
    with pytest.raises(porosim.SceneError, match="cannot import"):
        study.load("[case]\nfunction = 'porosim.study:nothing_here'\n[knobs]\nn = [1]\n")
