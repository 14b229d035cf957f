"""Issue 15 (core items 5, 6, 8, 10, 11, 12, 13): every bad input refused up front, by name;
the packing's state cannot be changed behind its back; files are written atomically and
say which path failed. Multi-solver results (item 3) are in test_scene_results.py."""

import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

import porosim
from porosim import Box, FileFormatError, Packing, ParameterError, SceneError, WriteError
from porosim.cli import main
from porosim.testing import packings
from porosim.validate import check_fraction, check_positive, check_real, check_seed

UM = porosim.units.um


@pytest.fixture(scope="module")
def bed():
    box = Box((1e-4,) * 3)
    return Packing([[30 * UM] * 3, [70 * UM] * 3], [10 * UM, 12 * UM], box,
                   info={"packer": "hand", "contact_tolerance": 1e-9})


# -- item 10: validators ---------------------------------------------------------------
@given(st.one_of(st.text(max_size=8), st.binary(max_size=4), st.booleans()))
def test_real_validators_refuse_strings_bytes_and_bools(value):
    for check in (check_real, check_positive, check_fraction):
        with pytest.raises(ParameterError, match=r"^x=.* is invalid: must be"):
            check("x", value)


@given(st.one_of(st.integers(max_value=-1), st.booleans(), st.floats(), st.text(max_size=3)))
def test_bad_seeds_are_refused_by_name(value):
    with pytest.raises(ParameterError, match=r"^seed=.* is invalid: must be"):
        check_seed("seed", value)


def test_packer_seed_checked_before_packing():
    box = Box((100 * UM,) * 3)
    law = porosim.distribution("uniform", low=5 * UM, high=8 * UM)
    rsa = porosim.packer("rsa", volume_fraction=0.05)
    for seed in (-1, True, 1.0, "1"):
        with pytest.raises(ParameterError, match=f"seed={seed!r} is invalid"):
            rsa.pack(box, law, seed=seed)
    assert rsa.pack(box, law, seed=np.int64(3)).info["seed"] == 3
    with pytest.raises(ParameterError, match="volume_fraction='0.3' is invalid: must be a finite real"):
        porosim.packer("rsa", volume_fraction="0.3")


@pytest.mark.parametrize("make, call", [
    (porosim.distribution, ("uniform", 20e-6, 40e-6)),
    (porosim.packer, ("rsa", 0.3)),
    (porosim.domain, ("box", (1e-3,) * 3)),
    (porosim.density, ("normal", "x")),
])
def test_positional_parameters_are_told_to_be_keywords(make, call):
    with pytest.raises(ParameterError, match=r"is invalid: parameters are keywords, e.g. \w+\("
                                             f"'{call[0]}', \\w+=...\\); '{call[0]}' takes"):
        make(*call)


# -- item 10: scenes and files ---------------------------------------------------------
@pytest.mark.parametrize("effects", [None, 3, [None], ["flow", 1]])
def test_effects_that_are_no_list_of_names_are_refused(bed, effects):
    with pytest.raises(SceneError, match=r"effects=.* is invalid: must be a list of effect "
                                         r"names .*available effects: .*flow"):
        porosim.Scene(bed, effects=effects)


@pytest.mark.parametrize("version", ["one", "1.5x", ""])
def test_unreadable_format_version_is_a_file_format_error(tmp_path, bed, version):
    ds = bed.to_dataset()
    ds.attrs["porosim_format_version"] = version
    ds.to_netcdf(tmp_path / "v.nc")
    with pytest.raises(FileFormatError, match=f"porosim_format_version={version!r}: must be an integer"):
        Packing.read(tmp_path / "v.nc")


@pytest.mark.parametrize("name", ["bed.nc", "bed.csv", "bed.vtp"])
def test_writing_onto_a_folder_names_it(tmp_path, bed, name):
    (tmp_path / name).mkdir()
    with pytest.raises(ParameterError, match=f"path='.*{name}' is invalid: it is a folder"):
        bed.write(tmp_path / name)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary left


FSIZE = textwrap.dedent("""
    import resource, sys, numpy as np, porosim
    from porosim import Box, Packing, WriteError
    n = 20000
    p = Packing(np.random.default_rng(0).uniform(0.1, 0.9, (n, 3)), np.full(n, 1e-3), Box((1, 1, 1)))
    path = sys.argv[1]
    open(path, "w").write("old")
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
    try:
        p.write(path)
    except WriteError as exc:
        print("WriteError:", exc)
    print("target:", open(path).read())
""")


@pytest.mark.parametrize("suffix", [".nc", ".csv"])
def test_file_size_limit_during_a_write_names_the_path_and_keeps_the_old_file(tmp_path, suffix):
    target = tmp_path / f"big{suffix}"
    out = subprocess.run([sys.executable, "-c", FSIZE, str(target)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"WriteError: writing {str(target)!r} failed" in out.stdout
    assert "file-size limit" in out.stdout and "target: old" in out.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


# -- item 12: stale temporaries --------------------------------------------------------
KILLED = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from porosim._atomic import atomic_write
    def slow(tmp):
        tmp.write_bytes(b"x" * 1000)
        print("writing", flush=True)
        time.sleep(60)
    atomic_write(Path(sys.argv[1]), slow)
""")


def test_temporary_of_a_killed_write_is_removed_by_the_next_write(tmp_path, bed):
    target = tmp_path / "bed.nc"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(target)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        stale = tmp_path / f".bed.nc.{proc.pid}.tmp"
        assert stale.exists()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert stale.exists() and not target.exists()
    live = tmp_path / f".bed.nc.{os.getppid()}.tmp"   # a running process's write is left alone
    live.write_bytes(b"busy")
    other = tmp_path / f".other.nc.{proc.pid}.tmp"     # another path's temporary too
    other.write_bytes(b"x")
    bed.write(target)
    assert Packing.read(target) == bed
    assert not stale.exists() and live.exists() and other.exists()


# -- item 6: no shared or unchecked state ----------------------------------------------
@given(packings(max_spheres=10, with_arrays=True))
def test_to_dataset_hands_out_copies(p):
    before = p.copy()
    ds = p.to_dataset()
    for name in ds.data_vars:
        values = ds[name].values
        if values.size and values.dtype.kind in "fiu":
            values[...] = -1
        elif values.size and values.dtype.kind == "b":
            values[...] = ~values
    assert p == before
    if len(p):
        assert math.isfinite(p.volume_fraction) and p.volume_fraction >= 0


@given(packings(max_spheres=10, with_arrays=False), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_positions_and_radii_cannot_be_corrupted(p, bad):
    if not len(p):
        return
    before = p.copy()
    with pytest.raises(ValueError, match="read-only"):
        p.positions[0, 0] = bad
    with pytest.raises(ValueError, match="read-only"):
        p.radii[0] = -1.0
    pos = p.positions.copy()
    pos[-1, 2] = bad
    with pytest.raises(ParameterError, match="positions contain NaN or infinite"):
        p.positions = pos
    with pytest.raises(ParameterError, match="positions has wrong shape"):
        p.positions = p.positions[:, :2]
    for r in (bad, 0.0, -1e-9):
        radii = p.radii.copy()
        radii[0] = r
        with pytest.raises(ParameterError, match="radii=.* are invalid: must be finite and > 0"):
            p.radii = radii
    assert p == before
    with pytest.raises(ParameterError, match="positions contain NaN"):
        Packing(pos, p.radii, p.domain)


# -- item 8: adding packings of different domains ---------------------------------------
def test_adding_packings_of_different_domains_is_refused_naming_both(bed):
    small = Box((5e-5,) * 3)
    other = Packing([[25 * UM] * 3], [5 * UM], small)
    with pytest.raises(ParameterError, match=r"other.domain=Box\(lengths=\[5e-05.*must equal "
                                             r"this packing's domain Box\(lengths=\[0.0001"):
        bed + other
    same = Packing([[50 * UM, 20 * UM, 80 * UM]], [5 * UM], Box((1e-4,) * 3))
    both = bed + same
    assert len(both) == 3 and both.domain == bed.domain and len(bed) == 2


# -- item 13: NaN in info ----------------------------------------------------------------
nan_info = st.dictionaries(st.text(min_size=1, max_size=5), st.one_of(
    st.floats(allow_nan=True), st.lists(st.floats(allow_nan=True), max_size=3),
    st.tuples(st.floats(allow_nan=True)),
    arrays(np.float64, 2, elements=st.floats(allow_nan=True))), max_size=4)


@settings(max_examples=20)
@given(packings(max_spheres=4), nan_info)
def test_equality_survives_nan_after_exact_round_trips(tmp_path_factory, p, info):
    p = Packing(p.positions, p.radii, p.domain, info={**p.info, "nan": float("nan"), **info},
                arrays={**p.arrays, "t": np.full(len(p), np.nan)})
    assert p == p and p == p.copy()
    assert Packing.from_dict(p.as_dict()) == p
    path = tmp_path_factory.mktemp("nan") / "bed.nc"
    p.write(path)
    assert Packing.read(path) == p
    changed = p.copy()
    changed.info["nan"] = 0.0
    assert changed != p


# -- item 5: the whole scene before any work ----------------------------------------------
@pytest.fixture
def no_work(monkeypatch):
    """Packing or running anything fails the test."""
    def forbidden(*args, **kwargs):
        raise AssertionError("work started before the scene was checked")
    monkeypatch.setattr(porosim.Packer, "pack", forbidden)
    monkeypatch.setattr(porosim.Solver, "run", forbidden)


@pytest.mark.parametrize("effects, options, match", [
    (["flow"], {"lbm": {"tau": 0.5}}, "tau=0.5 is invalid: must be > 0.5"),
    (["flow"], {"lbm": {"resolutio": 8}}, "solver 'lbm' has no parameter 'resolutio'"),
    (["flow", "conduction"], {"lbm": {}, "thermal": {"dt": -1.0, "duration": 1e-3}}, "dt=-1.0 is invalid"),
    (["conduction"], {"thermal": {}}, "duration=None is invalid without the laser effect"),
    (["flow"], {"lbm": {"drive": "force"}}, "drive='force' is invalid .* not periodic along axis='z'"),
    (["flow"], {"lbm": {"drive": "pressure", "streaming": "aa"}}, "streaming='aa' is invalid"),
    (["flw"], {}, "no installed solver provides the effect 'flw'"),
    (["flow"], {"lbn": {}}, "'lbn': no installed solver has that name"),
])
def test_scene_checks_every_solver_option_at_construction(bed, no_work, effects, options, match):
    with pytest.raises(ValueError, match=match):
        porosim.Scene(bed, effects=effects, **options)


def test_solver_run_checks_options_against_the_domain_first(bed, monkeypatch):
    lbm = porosim.solver("lbm", drive="force", resolution=8)

    def never(*args):
        raise AssertionError("ran")
    monkeypatch.setattr(type(lbm), "_run", never)
    with pytest.raises(ParameterError, match="drive='force' is invalid"):
        lbm.run(bed, ["flow"])


SCENE = """
[packing]
packer = "rsa"
seed = {seed}
[packing.domain]
name = "box"
lengths = [{length}, {length}, {length}]
[packing.radii]
name = "uniform"
low = {low}
high = "8 um"
[packing.params]
volume_fraction = 0.05
[scene]
effects = {effects}
{extra}
"""


def scene_file(tmp_path, *, seed="1", length='"100 um"', low='"5 um"', effects='["flow"]', extra=""):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.format(seed=seed, length=length, low=low, effects=effects, extra=extra))
    return path


BAD_SCENES = [
    (dict(extra="[lbm]\ntau = 0.5"), "tau=0.5 is invalid"),
    (dict(extra="[lbm]\nresolution = 2"), "resolution=2 is invalid"),
    (dict(effects='["flow", "teleport"]'), "no installed solver provides the effect 'teleport'"),
    (dict(effects='"flow, conduction"'), "no installed solver provides the effect 'flow, conduction'"),
    (dict(seed="-1"), r"seed.*=-1 is invalid"),
    (dict(extra="[lbm]\ndrive = \"force\""), "drive='force' is invalid"),
    (dict(effects='["conduction"]', extra="[thermal]\ndt = \"1 us\""),
     "duration=None is invalid without the laser effect"),
    (dict(effects='["conduction"]', extra="[thermal]\nduration = \"1 um\""),
     r"\[thermal\] duration='1 um' is invalid: 'um' is a unit of length, and \[thermal\] "
     "duration is a time; accepted units: time: s, ms, us, ns, minute"),
    (dict(extra="[[variants]]\nlabel = \"ok\"\n[[variants]]\nlabel = \"bad\"\n[variants.lbm]\ntau = 0.4"),
     "variant 'bad': tau=0.4 is invalid"),
]


@pytest.mark.parametrize("kwargs, match", BAD_SCENES)
def test_cli_refuses_a_bad_scene_before_packing_or_writing(tmp_path, capsys, no_work, kwargs, match):
    path = scene_file(tmp_path, **kwargs)
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("porosim: error:")
    assert re.search(match, err), err
    assert not out.exists()
    if "variants" not in kwargs.get("extra", ""):  # the API's from_toml, the same way
        with pytest.raises(ValueError, match=match):
            porosim.Scene.from_toml(path)


# -- item 11: CLI files and units --------------------------------------------------------
@pytest.mark.parametrize("name", ["nothere", "scene.tml", "missing.toml"])
def test_cli_names_a_missing_scene_file(tmp_path, capsys, name):
    assert main(["run", str(tmp_path / name), "-q", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"scene file {str(tmp_path / name)!r} cannot be read: no such file" in err
    assert "TOML" not in err and not (tmp_path / "out").exists()
    (tmp_path / "folder.toml").mkdir()
    assert main(["run", str(tmp_path / "folder.toml"), "-q"]) == 2
    assert "it is a folder" in capsys.readouterr().err


@pytest.mark.parametrize("micro", ["u", "\u00b5", "\u03bc"])
def test_both_micro_signs_are_accepted(tmp_path, micro):
    path = scene_file(tmp_path, length=f'"100 {micro}m"', low=f'"5 {micro}m"', effects="[]")
    from porosim.config import check_case, load_toml
    recipe, _, _ = check_case(load_toml(path))
    assert np.allclose(recipe.domain.bounds[1], 100e-6) and recipe.radii.support[0] == pytest.approx(5e-6)


@pytest.mark.parametrize("length, bad", [('"1 ms"', "ms"), ('"3 K"', "K"), ('"2 furlong"', "furlong")])
def test_lengths_with_wrong_or_unknown_units_are_refused_listing_the_accepted(tmp_path, no_work, length, bad):
    path = scene_file(tmp_path, length=length, effects="[]")
    with pytest.raises(SceneError, match=rf"\[packing.domain\] lengths='.* {bad}' is invalid: .*"
                                         r"accepted units: length: m, cm, mm, um, micron, nm"):
        porosim.Scene.from_toml(path)
    path = scene_file(tmp_path, low=length, effects="[]")
    with pytest.raises(SceneError, match=rf"\[packing.radii\]\.low='.* {bad}' is invalid"):
        porosim.Scene.from_toml(path)


@given(st.sampled_from(["ms", "s", "us", "K", "Pa", "kg", "W", "J"]), st.floats(0.1, 100))
def test_no_unit_of_another_dimension_passes_as_a_length(unit, x):
    from porosim.config import quantity
    with pytest.raises(SceneError, match="accepted units: length"):
        quantity(f"{x} {unit}", "length", "lengths")
    assert quantity(f"{x} um", "length") == pytest.approx(x * 1e-6)
