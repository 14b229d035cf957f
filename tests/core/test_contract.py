"""The plugin contract, enforced: solvers deliver what their ``effects`` promise, a name
is registered once, scenes take solver instances and refuse misspelt solver names before
any work, and domains are rebuilt from the class their description names."""

from __future__ import annotations

import json
import textwrap
import warnings

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim import Box, Packing, Scene, SceneError
from porosim.errors import OutputMissingError, PorosimError
from porosim.registry import PluginNameWarning, refresh


class Surface(porosim.Solver):
    """Specific surface (m-1) and, for 'count', the number of spheres; never registered."""

    name = "surface"
    effects = {"surface": ("specific_surface",), "count": ("spheres", "mean_radius")}

    def __init__(self, *, drop: tuple = ()):
        self.drop = tuple(drop)

    def _run(self, packing, effects, progress):
        ds = xr.Dataset()
        if "surface" in effects:
            ds["specific_surface"] = xr.DataArray(
                4 * np.pi * np.sum(packing.radii ** 2) / packing.domain.volume,
                attrs={"units": "m-1", "long_name": "specific surface area"})
        if "count" in effects:
            ds["spheres"] = xr.DataArray(len(packing), attrs={"units": "1", "long_name": "spheres"})
            ds["mean_radius"] = xr.DataArray(packing.radii.mean(),
                                             attrs={"units": "m", "long_name": "mean radius"})
        return ds.drop_vars([v for v in self.drop if v in ds])


@pytest.fixture
def bed():
    return Packing([[0.5] * 3, [0.2] * 3], [0.1, 0.05], Box((1, 1, 1)))


# --- solvers deliver what they promise ---------------------------------------------------
def test_a_solver_missing_a_promised_output_is_an_error_naming_both(bed):
    assert float(Surface().run(bed, ["surface"])["specific_surface"]) > 0
    with pytest.raises(OutputMissingError, match=r"solver 'surface'.*'mean_radius'") as err:
        Surface(drop=("mean_radius",)).run(bed, ["count"])
    assert isinstance(err.value, PorosimError) and "spheres" not in str(err.value).split("lacks")[0]
    # an output of an effect that was not asked for is not required
    Surface(drop=("spheres", "mean_radius")).run(bed, ["surface"])


# --- one name, one distribution ----------------------------------------------------------
def _dist(tmp_path, name, group, entry):
    info = tmp_path / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[porosim.{group}]\n{entry}\n")


def test_two_distributions_with_one_name_warn_naming_both(tmp_path, monkeypatch):
    _dist(tmp_path, "twin-one", "packers", "twin = twin_one:Packer")
    _dist(tmp_path, "twin-two", "packers", "twin = twin_two:Packer")
    _dist(tmp_path, "boxer", "domains", "box = boxer:Box")
    monkeypatch.syspath_prepend(str(tmp_path))
    refresh()
    try:
        with pytest.warns(PluginNameWarning, match=r"'twin'.*'twin-one'.*'twin-two'"):
            assert "twin" in porosim.available("packers")
        assert porosim.registry.provider("packers", "twin") in ("twin-one", "twin-two")
        with pytest.warns(PluginNameWarning, match=r"'box' of distribution 'boxer'.*built-in"):
            porosim.available("domains")
        assert type(porosim.domain("box", lengths=(1, 1, 1))) is Box
    finally:
        refresh()


def test_one_distribution_seen_twice_does_not_warn():
    refresh()
    with warnings.catch_warnings():
        warnings.simplefilter("error", PluginNameWarning)
        for group in porosim.registry.GROUPS:
            porosim.available(group)


# --- scenes ------------------------------------------------------------------------------
def test_a_scene_takes_a_solver_instance_registered_or_not(bed):
    scene = Scene(bed, effects=["surface", "count"], surface=Surface())
    plan = scene.plan()
    assert plan.solvers == ["surface"] and "drop=()" in str(plan)
    ds = scene.run()
    assert float(ds["spheres"]) == 2 and ds.attrs["solver"] == "surface"
    with pytest.raises(SceneError, match="it is the solver 'surface'"):
        Scene(bed, effects=["surface"], glow=Surface())
    with pytest.raises(SceneError, match="dict or a porosim Solver"):
        Scene(bed, effects=["surface"], surface=3)


def test_a_built_solver_of_an_installed_plugin_is_used_as_given(bed):
    lbm = porosim.solver("lbm", resolution=8, max_steps=10)
    plan = Scene(bed, effects=["flow"], lbm=lbm).plan()
    assert plan.steps[0][0] == "lbm" and plan.steps[0][2]["resolution"] == 8


def test_a_misspelt_solver_name_is_an_error_listing_the_installed_ones(bed):
    with pytest.raises(SceneError, match=r"'lmb'.*installed solvers: .*lbm.*thermal"):
        Scene(bed, effects=["flow"], lmb={"resolution": 64})


def test_a_misspelt_solver_table_fails_before_the_packing_is_built(tmp_path):
    (tmp_path / "scene.toml").write_text(textwrap.dedent("""
        [packing]
        file = "does-not-exist.nc"       # reading it would fail differently
        [scene]
        effects = ["flow"]
        [lmb]
        resolution = 64
    """))
    with pytest.raises(SceneError, match=r"option table\(s\) 'lmb'.*installed solvers: .*lbm"):
        Scene.from_toml(tmp_path / "scene.toml")
    from porosim.cli import main
    assert main(["run", str(tmp_path / "scene.toml"), "-o", str(tmp_path / "out")]) != 0
    assert not (tmp_path / "out" / "packing.nc").exists()


# --- domains from their descriptions -----------------------------------------------------
class Slab(porosim.Domain):
    """A box that nobody registered (m)."""

    def __init__(self, thickness):
        self.thickness = float(thickness)

    params = property(lambda self: {"thickness": self.thickness})
    volume = property(lambda self: self.thickness)
    bounds = property(lambda self: (np.zeros(3), np.array([1.0, 1.0, self.thickness])))
    faces = property(lambda self: ("zmin", "zmax", "rim"))

    def signed_distance(self, points):
        return Box((1.0, 1.0, self.thickness)).signed_distance(points)

    def face_distance(self, face, points):
        p = porosim.validate.as_points(points)
        return np.abs(p[:, 2] - (0.0 if face == "zmin" else self.thickness))


def test_from_dict_dispatches_on_module_and_class():
    slab = Slab(0.25)
    d = slab.as_dict()
    assert d["@module"] == __name__ and d["@class"] == "Slab"
    assert porosim.Domain.from_dict(json.loads(json.dumps(d))) == slab  # no registry involved
    with pytest.raises(ValueError, match="not a porosim Domain"):
        porosim.Domain.from_dict({**d, "@class": "Surface"})
    with pytest.raises(ValueError, match="@module"):
        porosim.Domain.from_dict({"name": "box", "params": {"lengths": [1, 1, 1]}})


def test_old_files_without_module_and_class_are_read_through_the_registry(tmp_path):
    p = Packing([[0.5] * 3], [0.1], Box((1, 1, 1), periodic=(True, False, False)))
    ds = p.to_dataset()
    old = json.loads(ds.attrs["domain"])
    ds.attrs["domain"] = json.dumps({"name": old["name"], "params": old["params"]})
    ds.to_netcdf(tmp_path / "old.nc")
    assert Packing.read(tmp_path / "old.nc").domain == p.domain


def test_default_capabilities_hold_for_any_domain():
    slab = Slab(0.5)
    assert slab.fills_bounds is False and slab.cavities == ()
    assert slab.bounds_minus_cavities is False
    assert slab.plane_faces == ("zmin", "zmax") and slab.curved_faces == ("rim",)
    assert slab.face_area("zmin") is None
    with pytest.raises(ValueError, match="face='top'"):
        slab.face_area("top")


def test_box_declares_its_capabilities():
    box = Box((1.0, 2.0, 3.0), periodic=(True, False, False))
    assert box.fills_bounds and box.bounds_minus_cavities and box.cavities == ()
    assert box.plane_faces == box.faces and box.curved_faces == ()
    assert [box.face_area(f) for f in box.faces] == [6.0, 6.0, 3.0, 3.0, 2.0, 2.0]


def test_packing_radii_must_be_a_law_not_a_bare_name():
    with pytest.raises(ValueError, match="radii='uniform' is invalid.*porosim.distribution"):
        porosim.packer("rsa", volume_fraction=0.1).pack(Box((1, 1, 1)), "uniform")
