"""The thermal solver never does nothing silently and refuses bad options by name (issue 15,
items 7 and 10): no contacts for conduction/bonding, a beam that misses the bed, zero
coefficients and a bonding that cannot happen give an EffectWarning; a negative or huge
contact tolerance, fixed_spheres="top", path="garbage" and incomplete path tables are
ParameterErrors naming the option."""

import math
import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import porosim
from porosim import units
from porosim.errors import ParameterError
from porosim_thermal import LaserPath, raster
from porosim_thermal.beds import lattice_bed
from porosim_thermal.solver import EffectWarning


def effect_warnings(fn):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in rec if issubclass(w.category, EffectWarning)]


@pytest.fixture(scope="module")
def rsa_bed():
    box = porosim.domain("box", lengths=(200 * units.um,) * 3)
    radii = porosim.distribution("uniform", low=10 * units.um, high=20 * units.um)
    return porosim.packer("rsa", volume_fraction=0.2).pack(box, radii, seed=1)


@pytest.fixture(scope="module")
def bed():
    return lattice_bed(6, 6, 2, spacing=28e-6)


def centre_path(p, speed=2.0):
    lo, hi = p.domain.bounds
    c = 0.5 * (lo + hi)
    return raster(c[:2], 0.5 * float(hi[0] - lo[0]), 5e-5, speed)


# -- item 7: effects that cannot act ------------------------------------------------------
def test_rsa_bed_without_contacts_warns_and_names_the_tolerance_that_works(rsa_bed):
    s = porosim.solver("thermal", path=centre_path(rsa_bed), output_times=3)
    ds, msgs = effect_warnings(lambda: s.run(rsa_bed, ["laser", "conduction", "bonding"]))
    assert ds.attrs["contacts"] == 0
    assert len(msgs) == 1 and "'conduction', 'bonding'" in msgs[0] and "rsa" in msgs[0]
    g = float(re.search(r"contact_tolerance >= ([0-9.e+-]+)", msgs[0]).group(1))
    # following the advice gives contacts (and no warning)
    s2 = porosim.solver("thermal", path=centre_path(rsa_bed), output_times=3,
                        contact_tolerance=1.001 * g)
    ds2, msgs2 = effect_warnings(lambda: s2.run(rsa_bed, ["laser", "conduction", "bonding"]))
    assert ds2.attrs["contacts"] >= 1 and not msgs2


def test_beam_that_misses_the_bed_warns(bed):
    s = porosim.solver("thermal", path=[[1.0, 1.0], [1.001, 1.0]])
    ds, msgs = effect_warnings(lambda: s.run(bed, ["laser"]))
    assert float(ds["absorbed_energy"][-1]) == 0.0
    assert len(msgs) == 1 and "'laser'" in msgs[0] and "laser_radius" in msgs[0]


def test_beam_that_reaches_the_bed_only_after_duration_warns(bed):
    lo, hi = bed.domain.bounds
    y = 0.5 * float(lo[1] + hi[1])
    far = float(hi[0]) + 1e-3  # starts 1 mm beyond the bed, reaches it after ~0.5 ms
    s = porosim.solver("thermal", path=[[far, y], [float(lo[0]), y]], scan_speed=2.0,
                       duration=1e-4)
    ds, msgs = effect_warnings(lambda: s.run(bed, ["laser"]))
    assert float(ds["absorbed_energy"][-1]) == 0.0
    assert len(msgs) == 1 and "before duration" in msgs[0]


@pytest.mark.parametrize("kw,effect", [({"laser_power": 0.0}, "laser"),
                                       ({"absorptivity": 0.0}, "laser"),
                                       ({"convection_conductance": 0.0}, "convection"),
                                       ({"gas_conductivity": 0.0}, "convection"),
                                       ({"contact_conductance": 0.0}, "conduction"),
                                       ({"emissivity": 0.0}, "radiation")])
def test_zero_coefficients_warn(bed, kw, effect):
    s = porosim.solver("thermal", path=centre_path(bed), output_times=3, **kw)
    ds, msgs = effect_warnings(lambda: s.run(bed, ["laser", effect] if effect != "laser" else ["laser"]))
    assert any(f"'{effect}'" in m for m in msgs)


def test_bonding_without_heat_warns_and_with_heat_does_not(bed):
    s = porosim.solver("thermal", duration=1e-4, output_times=3)
    ds, msgs = effect_warnings(lambda: s.run(bed, ["conduction", "bonding"]))
    assert any("'bonding'" in m and "sintering_temperature" in m for m in msgs)
    hot = bed.copy()
    T0 = np.full(len(bed), 300.0)
    T0[:4] = 1500.0
    hot.arrays["temperature"] = T0
    ds, msgs = effect_warnings(lambda: s.run(hot, ["conduction", "bonding"]))
    assert not msgs and ds.sizes["bond"] > 0


@given(shift=st.floats(-4e-4, 4e-4), jitter=st.floats(0.0, 0.6), gap=st.floats(0.0, 3e-6),
       seed=st.integers(0, 100), tol=st.one_of(st.none(), st.floats(0.0, 2e-6)))
@settings(max_examples=25)
def test_every_requested_effect_that_does_nothing_is_warned_about(shift, jitter, gap, seed, tol):
    """Random beds (spheres pulled apart by ``gap``) and beam paths shifted off the bed:
    a laser that absorbs nothing and a conduction without contacts are always warned
    about, and never when they act."""
    p = lattice_bed(4, 4, 1, spacing=20e-6 + 2 * gap, seed=seed, jitter=jitter,
                    radii=lambda n, rng: np.full(n, 10e-6))
    lo, hi = p.domain.bounds
    y = 0.5 * float(lo[1] + hi[1]) + shift
    path = LaserPath([[float(lo[0]), y], [float(hi[0]), y]], speed=2.0)
    s = porosim.solver("thermal", path=path, output_times=3, contact_tolerance=tol)
    ds, msgs = effect_warnings(lambda: s.run(p, ["laser", "conduction"]))
    laser_idle = float(ds["absorbed_energy"][-1]) == 0.0
    contacts_idle = ds.attrs["contacts"] == 0
    assert laser_idle == any("'laser'" in m for m in msgs)
    assert contacts_idle == any("'conduction'" in m for m in msgs)


# -- item 7/10: the contact tolerance ----------------------------------------------------
@pytest.mark.parametrize("tol", [-1.0, -1e-12, float("nan"), float("inf"), "big", True])
def test_contact_tolerance_must_be_a_finite_gap(tol):
    with pytest.raises(ParameterError, match="contact_tolerance"):
        porosim.solver("thermal", contact_tolerance=tol)


def test_contact_tolerance_wider_than_a_diameter_is_refused_before_the_pair_search(bed, monkeypatch):
    def no_search(*a, **k):
        raise AssertionError("pair search ran")
    s = porosim.solver("thermal", duration=1e-4, contact_tolerance=1.0)
    p = bed.copy()
    monkeypatch.setattr(type(p), "contact_pairs", no_search)
    with pytest.raises(ParameterError, match=r"contact_tolerance=1\.0.*mean sphere diameter"):
        s.run(p, ["conduction"])


# -- item 10: fixed_spheres and path -----------------------------------------------------
@pytest.mark.parametrize("bad", ["top", b"top", 3.5, [0.5, 1.0], [[0, 1]], {"a": 1}, ["0", "1"]])
def test_fixed_spheres_must_be_indices_or_a_mask(bad):
    with pytest.raises(ParameterError, match="fixed_spheres.*indices.*mask"):
        porosim.solver("thermal", fixed_spheres=bad)


def test_fixed_spheres_out_of_range_and_wrong_mask_length_are_named(bed):
    n = len(bed)
    for bad in ([n], [-n - 1], np.ones(n + 1, bool)):
        with pytest.raises(ParameterError, match="fixed_spheres"):
            porosim.solver("thermal", duration=1e-5, fixed_spheres=bad).run(bed, ["conduction"])
    ds = porosim.solver("thermal", duration=1e-5, fixed_spheres=[0, -1], output_times=2).run(
        bed, ["conduction"])  # negative indices count from the end, as in numpy
    assert ds.sizes["sphere"] == n


@pytest.mark.parametrize("bad,match", [
    ("garbage", "path='garbage'"), (3.0, "path=3.0"), (True, "path=True"),
    ([[0, 0]], r"path=.*shape \(1, 2\)"), ([["a", "b"], [1, 2]], "path="),
    ([[0, 0, 0, 0], [1, 1, 1, 1]], "path="),
    ({"raster": {"center": (0, 0)}}, r"path\.raster.*missing 'side', 'hatch'"),
    ({"raster": {"center": (0, 0), "side": 1e-4, "hatch": 1e-5, "sides": 2}}, r"unknown 'sides'"),
    ({"raster": "square"}, r"path\.raster='square'"),
    ({"raster": {"center": "mid", "side": 1e-4, "hatch": 1e-5}}, "center='mid'"),
    ({"raster": {"center": (0, 0), "side": 1e-4, "hatch": 1e-5, "layers": 1.5}}, "layers=1.5"),
    ({"raster": {"center": (0, 0), "side": 1e-4, "hatch": 1e-5, "serpentine": "yes"}}, "serpentine"),
    ({"raster": {"center": (0, 0), "side": [1e-4], "hatch": 1e-5}}, "side="),
    ({"points": [[0, 0], [1, 1]]}, r"missing 'speed'"),
    ({"points": [[0, 0], [1, 1]], "speed": 1.0, "on": ["x"]}, "on="),
    ({"spot": {"point": [0, 0]}}, r"path\.spot.*missing 'duration'"),
    ({"spot": {"point": "here", "duration": 1e-5}}, "point='here'"),
    ({"speed": 1.0}, r"missing 'points'"),
])
def test_bad_paths_are_parameter_errors_naming_what_is_wrong(bad, match):
    with pytest.raises(ParameterError, match=match):
        porosim.solver("thermal", path=bad)


def test_the_scene_file_table_with_a_missing_key_is_refused_by_name(tmp_path, bed):
    bed.write(tmp_path / "bed.nc")
    toml = f"""
[packing]
file = "{tmp_path / 'bed.nc'}"
[scene]
effects = ["laser"]
[thermal.path.raster]
center = [1e-4, 1e-4]
side = "120 um"
"""
    # the whole scene is checked when it is read (issue 15 item 5): nothing is packed or run
    with pytest.raises(ParameterError, match=r"path\.raster.*missing 'hatch'"):
        porosim.Scene.from_toml(toml)


# -- item 10: every keyword refused with its name ----------------------------------------
JUNK = st.one_of(st.none(), st.booleans(), st.text(max_size=5), st.just("top"),
                 st.floats(allow_nan=True, allow_infinity=True), st.integers(-3, 3),
                 st.lists(st.integers(-2, 2), max_size=2), st.lists(st.floats(), max_size=2),
                 st.dictionaries(st.sampled_from(["raster", "points", "spot", "x"]),
                                 st.integers(), max_size=1))
KEYWORDS = ["path", "scan_speed", "duration", "dt", "integrator", "output_times", "linear_solver",
            "laser_power", "laser_radius", "absorptivity", "laser_model", "beam_selection",
            "gas_conductivity", "solid_conductivity", "heat_capacity", "density",
            "ambient_temperature", "sintering_temperature", "mean_radius",
            "convection_conductance", "contact_conductance", "contact_model",
            "contact_radius_ratio", "emissivity", "solidus_temperature", "liquidus_temperature",
            "latent_heat", "fixed_spheres", "initial_temperature", "contact_tolerance", "max_steps",
            "threads"]


@given(name=st.sampled_from(KEYWORDS), value=JUNK)
@settings(max_examples=400)
def test_any_bad_keyword_is_a_parameter_error_naming_it(name, value):
    try:
        porosim.solver("thermal", **{name: value})
    except ParameterError as exc:
        assert name in str(exc) or (name == "path" and "path" in str(exc)) or (
            name == "liquidus_temperature" and "liquidus" in str(exc))
    # any other exception type fails the test


@given(name=st.sampled_from(["fixed_spheres", "output_times", "initial_temperature",
                             "contact_tolerance", "mean_radius"]), value=JUNK)
@settings(max_examples=60)
def test_accepted_values_run_or_fail_by_name(bed, name, value):
    """What construction lets through either runs or is refused at run time by name."""
    try:
        s = porosim.solver("thermal", duration=2e-5, **{name: value})
    except ParameterError:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ds = s.run(bed, ["conduction", "convection"])
        except ParameterError as exc:
            assert name in str(exc) or "initial temperatures" in str(exc) or "every sphere fixed" in str(exc)
            return
    assert np.all(np.isfinite(ds["temperature"].values))
