"""The lbm on MPI ranks (``mpiexec -n 2`` in a subprocess) against one process.

Populations must be bitwise those of one process; k is a sum over cells added in another
order (per rank, then over ranks), so it may differ in the last bits: within 1e-12.  The
force drive's fields are scaled by the force (bitwise equal), the pressure drive's by k
(equal within 1e-12).  Also: faults end the job with a clear error
instead of hanging, bad decompositions are refused before any work, and the pieces
(decomposition, percolation across the cuts) agree with their one-process twins.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from porosim.errors import ParameterError
from porosim_lbm import decomposition

from . import mpi_cases

HERE = Path(__file__).parent
MPIEXEC = Path(sys.executable).parent / "mpiexec"
needs_mpi = pytest.mark.skipif(
    not MPIEXEC.exists() or shutil.which("true") is None
    or __import__("importlib").util.find_spec("mpi4py") is None,
    reason="MPI extra not installed (pip install 'porosim-lbm[mpi]')")


def mpirun(ranks, *args, timeout=900, env=None):
    env = {**os.environ, **(env or {}), "PYTHONPATH": str(HERE.parent.parent)}
    env.pop("PMI_SIZE", None)
    return subprocess.run([str(MPIEXEC), "-n", str(ranks), sys.executable, "-m",
                           "tests.lbm.mpi_cases", *map(str, args)],
                          cwd=HERE.parent.parent, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def mpi_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("mpi")
    run = mpirun(2, out, *mpi_cases.CASES)
    assert run.returncode == 0, run.stderr[-4000:]
    run3 = mpirun(3, out, *mpi_cases.THREE_RANKS)
    assert run3.returncode == 0, run3.stderr[-4000:]
    return out, run.stderr + run3.stderr


def _compare(name, out):
    par = xr.open_dataset(out / f"{name}.nc")
    one = mpi_cases.solve(name, mpi="off", streaming="two")
    if name == "pressure-sealed":  # percolation, decided jointly: no path, k = 0, no run
        assert par.attrs["connected"] == one.attrs["connected"] == 0
        assert float(par["permeability"]) == float(one["permeability"]) == 0.0
        return par
    assert par.attrs["steps"] == one.attrs["steps"]
    assert np.array_equal(par["solid"].values, one["solid"].values)
    for v in ("velocity", "pressure"):
        a, b = par[v].values, one[v].values
        if par.attrs["drive"] == "force":  # fields scaled by the force: bitwise
            assert np.array_equal(a, b, equal_nan=True), v
        else:  # scaled by k (a sum in another order): the same factor, within 1e-12
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, equal_nan=True, err_msg=v)
    assert float(par["permeability"]) > 0
    assert float(par["permeability"]) == pytest.approx(float(one["permeability"]), rel=1e-12)
    assert float(par["porosity"]) == float(one["porosity"])
    return par


@needs_mpi
@pytest.mark.parametrize("name", list(mpi_cases.CASES))
def test_two_ranks_same_as_one_process(mpi_results, name):
    out, _ = mpi_results
    par = _compare(name, out)
    assert par.attrs["mpi_ranks"] == 2
    axis = mpi_cases.options(name).get("axis", "z")
    planes = par.attrs["lattice_shape"]["zyx".index(axis)] + 2 * par.attrs["buffer_layers"]
    assert sum(par.attrs["mpi_decomposition"]) == planes


@needs_mpi
def test_one_plane_slab_among_three_ranks(mpi_results):
    out, _ = mpi_results
    par = _compare("force-thin-slab", out)
    assert list(par.attrs["mpi_decomposition"]) == [9, 1, 6]


@needs_mpi
def test_slabs_of_buffer_planes_only(mpi_results):
    out, _ = mpi_results
    par = _compare("pressure-buffer-slabs", out)
    assert list(par.attrs["mpi_decomposition"]) == [2, 16, 2]
    assert list(par.attrs["mpi_piece_bounds"]) == [0, 0, 16, 16]


@needs_mpi
def test_decomposition_and_rank_lines_printed(mpi_results):
    _, err = mpi_results
    assert "lbm decomposition: 2 slabs along the flow axis" in err
    assert "lbm[mpi] rank 0/2" in err and "lbm[mpi] rank 1/2" in err
    assert "imbalance" in err


@needs_mpi
def test_fluid_balance_evens_the_fluid(mpi_results):
    out, _ = mpi_results
    par = xr.open_dataset(out / "pressure-fluid-balance.nc")
    fluid = np.array(par.attrs["mpi_fluid_cells"], float)
    plane = 16 * 16  # largest single-plane step of the cut
    assert abs(fluid[0] - fluid[1]) <= plane


@needs_mpi
def test_hung_rank_times_out_with_clear_error(tmp_path):
    run = mpirun(2, tmp_path, "force-cli", "fault=hang", "mpi_timeout=3", timeout=300)
    assert run.returncode != 0
    assert "no answer from another rank after 3 s" in run.stderr


@needs_mpi
def test_ranks_with_different_packings_refused(tmp_path):
    run = mpirun(2, tmp_path, "fault=unseeded", timeout=300)
    assert run.returncode != 0
    assert "MPI ranks hold different packings" in run.stderr
    assert "give the packer a seed" in run.stderr


@needs_mpi
def test_parallel_run_refuses_what_it_cannot_do(tmp_path):
    run = mpirun(2, tmp_path, "fault=refusals", timeout=300)
    assert run.returncode == 0, run.stderr[-4000:]
    assert "warm_start=True is invalid with MPI (2 ranks)" in run.stdout
    assert "streaming='aa' is invalid with MPI (2 ranks)" in run.stdout
    assert "kernel='pores' is invalid with MPI (2 ranks)" in run.stdout
    assert "slab 1 has 0 planes, thinner than the halo" in run.stdout
    assert "3 slabs for 2 MPI ranks" in run.stdout


@needs_mpi
def test_dead_rank_ends_the_job(tmp_path):
    run = mpirun(2, tmp_path, "force-cli", "fault=die", "mpi_timeout=5", timeout=300)
    assert run.returncode != 0


@pytest.fixture(scope="module")
def pieces_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pieces")
    tmpdir = tmp_path_factory.mktemp("tmpdir")  # the job's TMPDIR: the default fields folder
    run = mpirun(2, out, "fault=pieces", env={"TMPDIR": str(tmpdir)})
    assert run.returncode == 0, run.stderr[-4000:]
    return out, run.stdout, tmpdir


@needs_mpi
@pytest.mark.parametrize("name", list(mpi_cases.PIECES))
def test_parallel_vtk_reads_back_as_the_one_process_image(pieces_run, name, tmp_path):
    pv = pytest.importorskip("pyvista")
    from porosim_lbm.vtk import write_vti
    out, *_ = pieces_run
    one = mpi_cases.solve(name, mpi="off", streaming="two")
    a = pv.read(write_vti(one, tmp_path / "one.vti"))
    b = pv.read(out / f"{name}.pvti")
    assert a.dimensions == b.dimensions and a.origin == b.origin and a.spacing == b.spacing
    assert np.array_equal(a.cell_data["solid"], b.cell_data["solid"])
    for v in ("velocity", "pressure"):
        if one.attrs["drive"] == "force":  # bitwise, as the Dataset
            assert np.array_equal(a.cell_data[v], b.cell_data[v], equal_nan=True), v
        else:  # scaled by k (a sum in another order)
            np.testing.assert_allclose(b.cell_data[v], a.cell_data[v], rtol=1e-12, atol=0,
                                       equal_nan=True, err_msg=v)
    # one piece per rank; neighbouring pieces share the point plane of their cut
    axis = mpi_cases.options(name).get("axis", "z")
    ext = {"z": ["0 16 0 16 0 8", "0 16 0 16 8 16"], "x": ["0 8 0 16 0 16", "8 16 0 16 0 16"]}
    text = (out / f"{name}.pvti").read_text()
    for r, e in enumerate(ext[axis]):
        assert f'<Piece Extent="{e}" Source="{name}/{name}_{r}.vti"/>' in text


@needs_mpi
def test_fields_left_in_pieces_are_lazy_and_equal(pieces_run):
    import json
    out, *_ = pieces_run
    par = _compare("force-cli", out)  # the Dataset rank 0 returned, saved: bitwise
    assert par.attrs["mpi_fields"] == "pieces"
    held = json.loads((out / "force-cli.json").read_text())
    # rank 0 held a dask array of one chunk per rank's slab, never the whole field
    assert held["type"] == "dask.array.core.Array"
    assert held["chunks"] == [[3], [8, 8], [16], [16]]
    assert sorted(p.name for p in (out / "force-cli-fields").iterdir()) == ["fields_0.nc",
                                                                          "fields_1.nc"]
    gathered = json.loads((out / "pressure-halfway-x.json").read_text())
    assert gathered["type"] == "numpy.ndarray" and gathered["mpi_fields"] == "gathered"
    _compare("pressure-halfway-x", out)


@needs_mpi
def test_unwritable_pieces_fail_on_every_rank(pieces_run):
    out, stdout, _ = pieces_run
    for r in (0, 1):  # a fields folder under a file: refused before the run, on both ranks
        assert (f"rank {r} refused: lbm: fields_folder='{out / 'blocker' / 'fields'}'" in stdout)
        # rank 1 cannot write its piece: both ranks raise, naming the path and rank 1's error
        assert (f"rank {r} failed: writing the parallel VTK image '{out / 'full' / 'flow.pvti'}' "
                "failed (rank 1: OSError: [Errno 27] File too large)") in stdout
    # nothing half-written: no index, no pieces folder, no temporary
    assert list((out / "full").iterdir()) == []


@needs_mpi
def test_default_fields_folder_lives_as_long_as_the_result(pieces_run):
    import json
    out, stdout, tmpdir = pieces_run
    seen = json.loads((out / "default-folder.json").read_text())
    folder = Path(seen["folder"])
    assert folder.parent == tmpdir and folder.name.startswith("porosim-lbm-fields-")
    # each rank holds it while its result exists; a lazy part of the result keeps it
    assert seen["with_result"] == [".held.0", ".held.1", "fields_0.nc", "fields_1.nc"]
    assert seen["after_result"] is True
    one = mpi_cases.solve("force-cli", mpi="off", streaming="two")
    assert seen["part_sum"] == pytest.approx(float(one["velocity"].isel(z=slice(4, 12)).sum()),
                                             rel=1e-12)
    assert seen["after_part"] is False  # gone once neither rank reads it
    # a run whose pieces rank 1 could not write removed its folder before it raised
    for r in (0, 1):
        assert f"rank {r} failed pieces: lbm: writing the result's pieces in '{tmpdir}" in stdout
    assert json.loads((out / "default-failed.json").read_text()) == []
    # a result kept to the end: its folder was removed at the interpreter's exit
    kept = json.loads((out / "default-kept.json").read_text())
    assert kept["exists"] is True and Path(kept["folder"]).parent == tmpdir
    assert list(tmpdir.glob("porosim-lbm-fields-*")) == []


# -- pieces, in one process ------------------------------------------------------------
def test_balanced_cuts_share_the_weight():
    w = np.r_[np.full(10, 100.0), np.full(10, 10.0)]
    b = decomposition.balanced(w, 2)
    assert b[0] == 0 and b[-1] == 20
    left, right = w[:b[1]].sum(), w[b[1]:].sum()
    assert abs(left - right) <= w.max()
    assert decomposition.balanced(np.zeros(8), 4).tolist() == [0, 2, 4, 6, 8]


def test_every_slab_keeps_the_halo():
    w = np.r_[np.full(4, 1000.0), np.zeros(4)]
    b = decomposition.balanced(w, 4)
    assert (np.diff(b) >= decomposition.HALO).all()


def test_bad_decompositions_refused():
    with pytest.raises(ParameterError, match="ranks=5 is invalid.*4 planes"):
        decomposition.check_ranks(4, 5)
    with pytest.raises(ParameterError, match="thinner than the halo"):
        decomposition.from_counts([6, 0], 6, 2)
    with pytest.raises(ParameterError, match="add up to 5"):
        decomposition.from_counts([4, 1], 6, 2)
    with pytest.raises(ParameterError, match="3 slabs for 2 MPI ranks"):
        decomposition.from_counts([2, 2, 2], 6, 2)
    with pytest.raises(ParameterError, match="decomposition="):
        mpi_cases.porosim.solver("lbm", decomposition=[1.5, 2])


def test_slab_voxels_equal_the_whole_image():
    import porosim
    from porosim_lbm.distributed import slab_solid
    import porosim
    half = porosim.Packing(positions=mpi_cases.packing("pressure").positions,
                           radii=mpi_cases.packing("pressure").radii,
                           domain=porosim.domain("hemisphere", lengths=(mpi_cases.L,) * 3,
                                                 radii=(0.4 * mpi_cases.L, 0.3 * mpi_cases.L)))
    for drive, axis in (("force", "x"), ("pressure", "y"), ("walls", "z"), (half, "x")):
        p = mpi_cases.packing(drive) if isinstance(drive, str) else drive
        drive = drive if isinstance(drive, str) else "pressure"
        s = porosim.solver("lbm", resolution=16, axis=axis, buffer=2)
        dx, shape, whole, (c, r), per = s.grid(p)
        perm = {"z": (0, 1, 2), "y": (1, 0, 2), "x": (2, 1, 0)}[axis]
        nb = 2 if drive == "pressure" else 0
        inner = whole.transpose(perm)
        pad = np.zeros((nb,) + inner.shape[1:], bool)
        ref = np.concatenate([pad, inner, pad])
        cuts = [0, 1, 5, 11, ref.shape[0]]
        parts = [slab_solid(p, dx, shape, c, r, per, axis, nb, a, b) for a, b in zip(cuts, cuts[1:])]
        assert np.array_equal(np.concatenate(parts), ref)


SCENE = """
title = "two-rank check"
[packing]
packer = "rsa"
seed = 3
[packing.domain]
name = "box"
lengths = ["1 mm", "1 mm", "1 mm"]
[packing.radii]
name = "uniform"
low = "0.12 mm"
high = "0.2 mm"
[packing.params]
volume_fraction = 0.2
[scene]
effects = ["flow"]
[lbm]
resolution = 16
drive = "pressure"
tolerance = 1e-6
balance = "volume"
"""


@needs_mpi
def test_porosim_run_under_mpiexec(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    porosim_cmd = Path(sys.executable).parent / "porosim"
    run = subprocess.run([str(MPIEXEC), "-n", "2", str(porosim_cmd), "run", str(scene), "-q",
                          "-o", str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-4000:]
    assert run.stdout.count("wrote") == 2  # packing and result, printed once (rank 0)
    assert "lbm[mpi] rank 1/2" in run.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["packing.nc", "result.nc"]
    par = xr.open_dataset(tmp_path / "out" / "result.nc")
    assert par.attrs["mpi_ranks"] == 2
    one = mpi_cases.solve("pressure-cli", mpi="off")
    assert float(par["permeability"]) == pytest.approx(float(one["permeability"]), rel=1e-12)
