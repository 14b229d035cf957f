"""Registry (lazy entry points, clear errors) and scenes (only the solvers the effects need)."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import xarray as xr

import porosim
from porosim import Box, Packing, PluginError, Scene, SceneError, UnknownNameError
from porosim.registry import effect_providers, refresh

FAKE_SOLVERS = '''
import numpy as np, xarray as xr, porosim

class GlowSolver(porosim.Solver):
    name = "glow"
    effects = {"glow": ("brightness",), "hum": ("loudness",)}
    def __init__(self, *, gain=1.0):
        self.gain = porosim.validate.check_positive("gain", gain)
    def _run(self, packing, effects, progress):
        ds = xr.Dataset()
        if "glow" in effects:
            ds["brightness"] = xr.DataArray(self.gain * len(packing), attrs={"units": "1", "long_name": "brightness"})
        if "hum" in effects:
            ds["loudness"] = xr.DataArray(float(packing.radii.sum()), attrs={"units": "m", "long_name": "loudness"})
        return ds
'''


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch):
    """A distribution 'fakeplug' with a working solver, a solver whose module raises on
    import, and a packer whose module does not exist."""
    dist = tmp_path / "fakeplug-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeplug\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(textwrap.dedent("""
        [porosim.packers]
        broken = fakeplug_missing_module:Thing
        [porosim.solvers]
        glow = fakeplug_glow:GlowSolver
        explode = fakeplug_explode:Explode
        [porosim.effects]
        glow = fakeplug_glow:GlowSolver
        hum = fakeplug_glow:GlowSolver
        boom = fakeplug_explode:Explode
    """))
    (tmp_path / "fakeplug_glow.py").write_text(FAKE_SOLVERS)
    (tmp_path / "fakeplug_explode.py").write_text("raise RuntimeError('this plugin must never be imported')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    refresh()
    yield tmp_path
    for mod in ("fakeplug_glow", "fakeplug_explode"):
        sys.modules.pop(mod, None)
    refresh()


def test_listing_and_an_unrelated_scene_import_no_plugin(fake_plugins):
    code = textwrap.dedent("""
        import sys, numpy as np
        before = set(sys.modules)
        import porosim
        for g in ("packers", "domains", "distributions", "densities", "solvers"):
            porosim.available(g)
        bed = porosim.Packing([[0.5] * 3], [0.1], porosim.Box((1, 1, 1)))
        porosim.Scene(bed, effects=[]).plan()
        def plugins():
            new = {m.split(".")[0] for m in set(sys.modules) - before}
            return sorted(m for m in new if m.startswith("porosim_") or m.startswith("fakeplug"))
        assert not plugins(), plugins()
        # the scene checks the options of the solver its effects need (it imports that one only)
        scene = porosim.Scene(bed, effects=["glow"])
        print(scene.plan())
        assert plugins() == ["fakeplug_glow"], plugins()
        scene.run()
        assert "fakeplug_glow" in sys.modules and "fakeplug_explode" not in sys.modules
        print("ok")
    """)
    env_path = f"{fake_plugins}"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert "solver 'glow'" in out.stdout and out.stdout.strip().endswith("ok")


def test_unknown_name_lists_known_names():
    with pytest.raises(UnknownNameError, match="unknown packer 'nope'; known packers:"):
        porosim.packer("nope")
    with pytest.raises(ValueError, match="known domains: .*box"):
        porosim.domain("sphere-of-doom")
    with pytest.raises(ValueError, match="group='packer' is invalid"):
        porosim.available("packer")


def test_broken_plugin_names_distribution_and_cause(fake_plugins):
    assert "broken" in porosim.available("packers")  # listing still works
    with pytest.raises(PluginError, match=r"fakeplug.*ModuleNotFoundError.*fakeplug_missing_module"):
        porosim.packer("broken")
    with pytest.raises(PluginError, match="RuntimeError: this plugin must never be imported"):
        porosim.solver("explode")


def test_scene_runs_each_solver_once_and_only_requested_terms(fake_plugins):
    p = Packing([[0.5] * 3, [0.2] * 3], [0.1, 0.05], Box((1, 1, 1)))
    assert effect_providers()["glow"] == ["glow"]
    scene = Scene(p, effects=["glow"], glow={"gain": 2.0})
    plan = scene.plan()
    assert plan.solvers == ["glow"] and "gain=2.0" in str(plan)
    ds = scene.run()
    assert float(ds["brightness"]) == 4.0 and "loudness" not in ds
    both = Scene(p, effects=["glow", "hum"]).run()
    assert both.attrs["effects"] == "glow,hum" and float(both["loudness"]) == pytest.approx(0.15)
    assert "fakeplug_explode" not in sys.modules


def test_scene_errors(fake_plugins):
    p = Packing([[0.5] * 3], [0.1], Box((1, 1, 1)))
    with pytest.raises(SceneError, match="no installed solver provides the effect 'teleport'.*glow"):
        Scene(p, effects=["teleport"]).plan()
    with pytest.raises(ValueError, match="gain"):
        Scene(p, effects=["glow"], glow={"gain": -1}).run()
    with pytest.raises(ValueError, match="no parameter 'colour'"):
        Scene(p, effects=["glow"], glow={"colour": "red"}).run()
    with pytest.warns(UserWarning, match="no requested effect needs"):
        Scene(p, effects=["glow"], lbm={"resolution": 8}).plan()
    with pytest.raises(SceneError, match="Packing"):
        Scene("bed.nc", effects=["glow"])


def test_runtime_registration_and_classes_accepted():
    class Tiny(porosim.Packer):
        name = "tiny"

        def __init__(self, *, count=2):
            self.count = count

        def _pack(self, domain, radii, rng, progress):
            r = radii.sample(self.count, rng) * 0 + 0.01
            return Packing(0.5 + 0.1 * np.arange(self.count)[:, None] * np.ones(3), r, domain)

    porosim.register("packers", "tiny", Tiny)
    try:
        assert "tiny" in porosim.available("packers")
        assert porosim.registry.provider("packers", "tiny") == "registered at run time"
        p = porosim.packer("tiny", count=3).pack(Box((2, 2, 2)), porosim.distribution("constant", radius=1.0), seed=4)
        assert len(p) == 3 and p.info["packer"] == "tiny" and p.info["seed"] == 4
        assert p.info["parameters"] == {"count": 3}
        assert len(porosim.packer(Tiny).pack(Box((2, 2, 2)), "constant" and porosim.distribution("constant", radius=1.0))) == 2
        with pytest.raises(ValueError, match="seed"):
            porosim.packer(Tiny).pack(Box((2, 2, 2)), porosim.distribution("constant", radius=1.0), seed="x")
    finally:
        porosim.registry.unregister("packers", "tiny")


def test_scene_from_toml_with_units(fake_plugins, tmp_path):
    bed = Packing([[5e-4] * 3], [20e-6], Box((1e-3,) * 3))
    bed.write(tmp_path / "bed.nc")
    (tmp_path / "scene.toml").write_text(textwrap.dedent("""
        [packing]
        file = "bed.nc"
        [scene]
        effects = ["hum"]
        [glow]
        gain = "2 um"
    """))
    scene = Scene.from_toml(tmp_path / "scene.toml")
    assert scene.solver_options == {"glow": {"gain": pytest.approx(2e-6)}}
    assert float(scene.run()["loudness"]) == pytest.approx(20e-6)
    with pytest.raises(SceneError, match="malformed"):
        Scene.from_toml("[packing\nfile=1\n")
