"""Nothing half-written is left behind: the parallel VTK image is written all or nothing
(a failure injected while a piece or the index is written), and the temporary folder of an
MPI result's pieces is held by its readers and removed by the last rank to let go
(``porosim_lbm._scratch``; the MPI run itself is tested in test_mpi.py)."""

import gc
import subprocess
import sys
import warnings

import numpy as np
import pytest

import porosim
from porosim_lbm import _scratch, vtk
from porosim_lbm.solver import ResolutionWarning


@pytest.fixture(scope="module")
def flow():
    box = porosim.domain("box", lengths=(1e-3,) * 3, periodic=(True,) * 3)
    p = porosim.Packing(positions=np.array([[5e-4] * 3]), radii=np.array([3e-4]), domain=box)
    with warnings.catch_warnings():  # 3.6 cells per diameter: coarse, and enough here
        warnings.simplefilter("ignore", ResolutionWarning)
        return porosim.solver("lbm", resolution=6, tau=1.5).run(p)


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_failed_piece_leaves_nothing_and_the_next_write_works(flow, tmp_path, monkeypatch):
    real, calls = vtk._write_file, []

    def second_fails(path, *args):
        calls.append(path.name)
        if len(calls) == 2:
            path.write_bytes(b"half a piece")
            raise OSError(28, "No space left on device")
        return real(path, *args)

    monkeypatch.setattr(vtk, "_write_file", second_fails)
    with pytest.raises(porosim.WriteError, match="No space left.*no piece and no index"):
        vtk.write_pvti(flow, tmp_path / "flow.pvti", pieces=3)
    assert calls == ["flow_0.vti", "flow_1.vti"]
    assert _names(tmp_path) == []  # no index, no pieces folder, no hidden staging folder
    monkeypatch.setattr(vtk, "_write_file", real)
    vtk.write_pvti(flow, tmp_path / "flow.pvti", pieces=3)
    assert _names(tmp_path) == ["flow", "flow.pvti"]
    assert _names(tmp_path / "flow") == ["flow_0.vti", "flow_1.vti", "flow_2.vti"]


def test_failed_rewrite_keeps_the_older_set(flow, tmp_path, monkeypatch):
    index = vtk.write_pvti(flow, tmp_path / "flow.pvti", pieces=3)
    before = {p.name: p.read_bytes() for p in [index, *(tmp_path / "flow").iterdir()]}

    def no_index(path, write):
        raise porosim.WriteError(f"writing {str(path)!r} failed (injected)")

    monkeypatch.setattr(vtk, "atomic_write", no_index)  # the pieces are complete, the index not
    with pytest.raises(porosim.WriteError, match="injected.*no piece and no index"):
        vtk.write_pvti(flow, index, pieces=2)
    assert _names(tmp_path) == ["flow", "flow.pvti"]
    assert {p.name: p.read_bytes() for p in [index, *(tmp_path / "flow").iterdir()]} == before
    monkeypatch.undo()
    vtk.write_pvti(flow, index, pieces=2)  # the new set replaces the old one whole
    assert _names(tmp_path) == ["flow", "flow.pvti"]
    assert _names(tmp_path / "flow") == ["flow_0.vti", "flow_1.vti"]
    assert "flow_2.vti" not in index.read_text()


def test_pieces_folder_that_is_a_file_refused(flow, tmp_path):
    (tmp_path / "flow").write_text("not a folder")
    with pytest.raises(porosim.WriteError, match="the pieces' folder, is a file"):
        vtk.write_pvti(flow, tmp_path / "flow.pvti", pieces=2)
    assert _names(tmp_path) == ["flow"]


class Reader:  # stands in for a piece's file manager
    closed = False

    def close(self):
        self.closed = True


def test_folder_held_until_every_rank_lets_go(tmp_path):
    folder = tmp_path / "porosim-lbm-fields-x"
    folder.mkdir()
    (folder / "fields_0.nc").write_bytes(b"piece")
    holds = [_scratch.Hold(folder, rank) for rank in (0, 1)]
    readers = [Reader(), Reader()]
    holds[0].attach(readers[0])
    holds[0].attach(readers[1])
    holds[1].release()  # rank 1 is done: rank 0 still holds the folder
    holds[1].release()  # idempotent
    assert _names(folder) == [".held.0", "fields_0.nc"]
    del holds
    gc.collect()
    assert folder.is_dir()  # kept by rank 0's readers, not by the Hold object
    readers.pop()
    gc.collect()
    assert folder.is_dir()
    readers.pop()
    gc.collect()
    assert not folder.exists() and _names(tmp_path) == []


def test_hold_without_readers_lets_go_when_collected(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    hold = _scratch.Hold(folder, 0)
    assert hold.held and _names(folder) == [".held.0"]
    del hold
    gc.collect()
    assert not folder.exists()


def test_held_folder_removed_at_exit_after_its_readers_are_closed(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    script = ("import sys; from pathlib import Path; from porosim_lbm import _scratch\n"
              "class Reader:\n"
              "    def close(self): print('closed', Path(sys.argv[1]).is_dir())\n"
              "hold, reader = _scratch.Hold(Path(sys.argv[1]), 0), Reader()\n"
              "hold.attach(reader)\n"
              "del hold\n")  # the reader lives until the interpreter exits
    run = subprocess.run([sys.executable, "-c", script, str(folder)], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "closed True\n"  # closed while the folder was still there
    assert not folder.exists()
