"""Files: foreign or damaged netCDF gives a clear error; writes are atomic. CLI commands."""

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim import Box, FileFormatError, Packing
from porosim.cli import main


@pytest.fixture
def bed():
    return Packing([[1e-4, 2e-4, 3e-4], [5e-4, 5e-4, 5e-4]], [5e-5, 8e-5], Box((1e-3,) * 3),
                   info={"packer": "hand", "contact_tolerance": 1e-9},
                   arrays={"face_zmin": np.array([True, False])})


def test_foreign_netcdf_is_refused(tmp_path):
    path = tmp_path / "foreign.nc"
    xr.Dataset({"t": ("x", np.arange(3.0))}).to_netcdf(path)
    with pytest.raises(FileFormatError, match="not a porosim file"):
        Packing.read(path)
    with pytest.raises(FileFormatError, match="not a porosim file"):
        porosim.open_result(path)


def test_corrupted_file_is_refused(tmp_path, bed):
    path = tmp_path / "bed.nc"
    bed.write(path)
    data = bytearray(path.read_bytes())
    path.write_bytes(bytes(data[: len(data) // 3]))
    with pytest.raises(FileFormatError, match="not a readable netCDF4 file"):
        Packing.read(path)
    (tmp_path / "text.nc").write_text("hello")
    with pytest.raises(FileFormatError):
        Packing.read(tmp_path / "text.nc")
    with pytest.raises(FileNotFoundError):
        Packing.read(tmp_path / "missing.nc")


def test_damaged_attributes_and_future_versions(tmp_path, bed):
    ds = bed.to_dataset()
    ds.attrs["info"] = "{not json"
    ds.to_netcdf(tmp_path / "a.nc")
    with pytest.raises(FileFormatError, match="damaged"):
        Packing.read(tmp_path / "a.nc")
    ds = bed.to_dataset()
    ds.attrs["porosim_format_version"] = 99
    ds.to_netcdf(tmp_path / "b.nc")
    with pytest.raises(FileFormatError, match="version 99"):
        Packing.read(tmp_path / "b.nc")


def test_interrupted_write_leaves_no_half_file(tmp_path, bed, monkeypatch):
    target = tmp_path / "bed.nc"
    bed.write(target)
    before = target.read_bytes()

    def crash(self, path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(b"CDF half written")
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", crash)
    bigger = bed + bed
    with pytest.raises(KeyboardInterrupt):
        bigger.write(target)
    assert target.read_bytes() == before  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bed.nc"]  # no temporary left
    with pytest.raises(KeyboardInterrupt):
        bed.write(tmp_path / "new.nc")
    assert not (tmp_path / "new.nc").exists()


def test_result_round_trip(tmp_path):
    ds = xr.Dataset({"permeability": xr.DataArray(1e-12, attrs={"units": "m2", "long_name": "k"})})
    porosim.write_result(ds, tmp_path / "r.nc")
    back = porosim.open_result(tmp_path / "r.nc")
    assert float(back["permeability"]) == 1e-12 and back.attrs["porosim_format"] == "result"


def test_cli_plugins_and_info(tmp_path, bed, capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "domains:" in out and "box" in out and "porosim (built-in)" in out
    bed.write(tmp_path / "bed.nc")
    assert main(["info", str(tmp_path / "bed.nc")]) == 0
    out = capsys.readouterr().out
    assert "spheres            2" in out and "packer             hand" in out
    xr.Dataset({"a": ("x", [1.0])}).to_netcdf(tmp_path / "foreign.nc")
    assert main(["info", str(tmp_path / "foreign.nc")]) == 2
    assert "not a porosim file" in capsys.readouterr().err


def test_cli_run_scene_file(tmp_path, bed, capsys):
    bed.write(tmp_path / "bed.nc")
    (tmp_path / "scene.toml").write_text('[packing]\nfile = "bed.nc"\n')
    assert main(["run", str(tmp_path / "scene.toml"), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "volume fraction" in out
    assert Packing.read(tmp_path / "out" / "packing.nc") == bed
    (tmp_path / "bad.toml").write_text('[packing]\npacker = "nope"\n[packing.radii]\nname="uniform"\nlow=1\nhigh=2\n')
    assert main(["run", str(tmp_path / "bad.toml"), "-o", str(tmp_path / "o2"), "-q"]) == 2
    assert "unknown packer 'nope'" in capsys.readouterr().err


def test_cli_variants_write_a_summary(tmp_path, capsys):
    import porosim

    class Line(porosim.Packer):
        name = "line"

        def __init__(self, *, count=2):
            self.count = count

        def _pack(self, domain, radii, rng, progress):
            x = (np.arange(self.count) + 0.5) / self.count
            return Packing(np.c_[x, np.full_like(x, 0.5), np.full_like(x, 0.5)],
                           np.full(self.count, 0.1), domain)

    porosim.register("packers", "line", Line)
    try:
        (tmp_path / "s.toml").write_text(
            '[packing]\npacker = "line"\n[packing.domain]\nname = "box"\nlengths = [1, 1, 1]\n'
            '[packing.radii]\nname = "constant"\nradius = 0.1\n'
            '[[variants]]\nlabel = "two"\n[variants.packing.params]\ncount = 2\n'
            '[[variants]]\nlabel = "three"\n[variants.packing.params]\ncount = 3\n'
            '[variants.reference]\nspheres = 3\n')
        assert main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "o"), "-q"]) == 0
        summary = porosim.open_result(tmp_path / "o" / "summary.nc")
        assert summary["spheres"].values.tolist() == [2.0, 3.0]
        assert np.isnan(summary["spheres_reference"].values[0]) and summary["spheres_reference"].values[1] == 3
        assert (tmp_path / "o" / "summary.md").exists() and not (tmp_path / "o" / "summary.png").exists()
        assert len(Packing.read(tmp_path / "o" / "packing_three.nc")) == 3
    finally:
        porosim.registry.unregister("packers", "line")
