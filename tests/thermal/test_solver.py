"""The thermal solver through porosim's registry and Scene: effects, outputs, options."""

import math
import subprocess
import sys

import numpy as np
import pytest

import porosim
from porosim import units
from porosim.errors import ParameterError
from porosim_thermal import LaserPath, bond_graph, raster
from porosim_thermal.beds import lattice_bed

Q, RL, RHO, CP = 100.0, 50e-6, 8000.0, 500.0


@pytest.fixture(scope="module")
def bed():
    return lattice_bed(12, 12, 2, spacing=28e-6)


def path_over(bed, speed=1.0):
    lo, hi = bed.domain.bounds
    c = 0.5 * (lo + hi)
    return raster(c[:2], 1.2e-4, 5e-5, speed)


def test_registered_with_all_effects():
    assert "thermal" in porosim.available("solvers")
    s = porosim.solver("thermal")
    assert type(s).__name__ == "ThermalSolver" and s.name == "thermal"
    prov = porosim.registry.effect_providers()
    for e in ("laser", "conduction", "convection", "radiation", "bonding", "melting"):
        assert prov[e] == ["thermal"]
        assert "temperature" in s.effects[e]


def test_paper_defaults_in_si():
    s = porosim.solver("thermal")
    assert s.laser_power == 100 and s.laser_radius == pytest.approx(50 * units.um)
    assert s.heat_capacity == 500 and s.density == pytest.approx(8e-12 * 1e-3 / 1e-18)
    assert (s.ambient_temperature, s.sintering_temperature) == (300, 1000)
    assert math.pi * s.solid_conductivity * 14.14e-6 / 2 == pytest.approx(3.33e-4, rel=1e-3)
    assert math.pi * s.gas_conductivity * 14.14e-6 / 2 == pytest.approx(5.82e-6, rel=1e-3)


def test_flow_scene_never_imports_thermal():
    code = ("import sys, porosim; porosim.available('solvers'); porosim.registry.effect_providers();"
            "assert 'porosim_thermal' not in sys.modules, 'imported'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("kw,match", [({"integrator": "rk4"}, "integrator"),
                                      ({"absorptivity": 1.5}, "absorptivity"),
                                      ({"laser_model": "gauss"}, "laser_model"),
                                      ({"dt": -1.0}, "dt"),
                                      ({"liquidus_temperature": 1000.0}, "liquidus_temperature")])
def test_bad_parameters_name_themselves(kw, match):
    with pytest.raises(ParameterError, match=match):
        porosim.solver("thermal", **kw)


def test_conduction_alone_assembles_no_laser_or_convection(bed):
    T0 = np.full(len(bed), 300.0)
    T0[:10] = 1200.0
    p = bed.copy()
    p.arrays["temperature"] = T0
    scene = porosim.Scene(p, effects=["conduction"], thermal={"duration": 2e-4})
    assert scene.plan().solvers == ["thermal"]
    ds = scene.run()
    for name in ("absorbed_energy", "convected_energy", "radiated_energy", "bond_i", "beam_x"):
        assert name not in ds
    C = 4 / 3 * np.pi * RHO * CP * bed.radii ** 3
    assert C @ ds["temperature"].values[-1] == pytest.approx(C @ T0, rel=1e-12)
    assert float(ds["temperature"].min()) >= 300 - 1e-9 and float(ds["temperature"].max()) <= 1200 + 1e-9
    assert float(ds["temperature"][-1, 10]) > 300.0   # heat spread


def test_full_scene_outputs_and_cf_attributes(bed, tmp_path):
    scene = porosim.Scene(bed, effects=["laser", "conduction", "convection", "bonding"],
                          thermal={"path": path_over(bed), "output_times": 11})
    ds = scene.run()
    assert ds["temperature"].dims == ("time", "sphere")
    assert ds["temperature"].shape == (11, len(bed))
    for name, var in ds.variables.items():
        assert "units" in var.attrs, name
        assert "long_name" in var.attrs, name
    assert ds["temperature"].attrs["units"] == "K" and ds["time"].attrs["units"] == "s"
    assert ds.attrs["Conventions"].startswith("CF")
    assert float(ds["peak_temperature"].max()) > 1000
    assert np.all(ds["peak_temperature"] >= ds["temperature"].max("time") - 1e-9)
    # bonds: only between touching spheres, both heated past T_S, never lost
    pairs = set(zip(*[a.tolist() for a in bed.contact_pairs()[:2]]))
    bi, bj, bt = ds["bond_i"].values, ds["bond_j"].values, ds["bond_time"].values
    assert len(bi) > 0
    assert all((a, b) in pairs for a, b in zip(bi, bj))
    peak = ds["peak_temperature"].values
    assert np.all(peak[bi] > 1000) and np.all(peak[bj] > 1000)
    assert np.all(np.diff(ds["bond_count"].values) >= 0)
    assert np.all(np.diff(ds["bonded_fraction"].values) >= 0)
    assert np.all((bt >= 0) & (bt <= float(ds.time[-1])))
    g = bond_graph(ds)
    assert g.number_of_edges() == len(bi)
    solver = porosim.solver("thermal", path=path_over(bed), output_times=11)
    solver.run(bed, ["laser", "conduction", "convection", "bonding"])
    assert set(map(frozenset, g.edges)) == set(map(frozenset, solver.bond_graph_.edges))
    assert all(solver.bond_graph_.edges[a, b]["time"] == t for a, b, t in zip(bi, bj, bt))
    assert int(ds["bonded"].sum()) == len(set(bi) | set(bj))
    # energy budget closes with convection
    assert np.abs(ds["energy_residual"]).max() <= 1e-10 * float(ds["absorbed_energy"][-1])
    # the result file round-trips
    path = porosim.write_result(ds, tmp_path / "thermal.nc")
    back = porosim.open_result(path)
    np.testing.assert_array_equal(back["temperature"].values, ds["temperature"].values)


def test_seed_rule_heats_every_sphere_at_the_same_rate():
    box = porosim.domain("box", lengths=(1e-3, 1e-3, 1e-4))
    pos = [[3e-4, 5e-4, 5e-5], [3.3e-4, 5e-4, 5e-5]]
    p = porosim.Packing(positions=pos, radii=[5e-6, 20e-6], domain=box)
    path = LaserPath.spot([3.15e-4, 5e-4], 1e-5)
    ds = porosim.solver("thermal", path=path, output_times=[1e-5]).run(p, ["laser"])
    rate = Q / (4 / 3 * math.pi * RL ** 3 * RHO * CP)
    assert rate == pytest.approx(4.77e7, rel=1e-2)
    np.testing.assert_allclose(ds["temperature"].values[-1] - 300, rate * 1e-5, rtol=1e-12)


def test_power_conserving_rule_absorbs_exactly_absorptivity_times_power(bed):
    path = path_over(bed)
    ds = porosim.solver("thermal", path=path, laser_model="conserving", absorptivity=0.4).run(
        bed, ["laser", "conduction"])
    on_time = path.on_length / path.speed
    assert float(ds["absorbed_energy"][-1]) == pytest.approx(0.4 * Q * on_time, rel=1e-9)
    assert float(np.abs(ds["energy_residual"]).max()) < 1e-12


def test_visible_option_shields_the_lower_layer(bed):
    path = path_over(bed)
    z = bed.positions[:, 2]
    low = z < z.mean()
    seen = porosim.solver("thermal", path=path, beam_selection="visible").run(bed, ["laser"])
    alls = porosim.solver("thermal", path=path).run(bed, ["laser"])
    assert float(seen["peak_temperature"][low].max()) == 300.0
    assert float(alls["peak_temperature"][low].max()) > 1000
    assert float(seen["peak_temperature"][~low].max()) > 1000


def test_batchelor_obrien_contact_conductance():
    box = porosim.domain("box", lengths=(1e-3, 1e-3, 1e-3))
    r = 14e-6
    p = porosim.Packing(positions=[[5e-4, 5e-4, 5e-4], [5e-4 + 2 * r, 5e-4, 5e-4]], radii=[r, r], domain=box,
                        arrays={"temperature": np.array([1000.0, 300.0])})
    C = 4 / 3 * math.pi * r ** 3 * RHO * CP
    for model, k in (("seed", math.pi * 15 * r / 2), ("batchelor-obrien", 2 * 15 * 0.1 * r / 2)):
        D = 0.5 * C / (2 * k)
        ds = porosim.solver("thermal", contact_model=model, duration=D, dt=D / 2000,
                            integrator="crank-nicolson", output_times=[D]).run(p, ["conduction"])
        diff = float(ds["temperature"][-1, 0] - ds["temperature"][-1, 1])
        assert diff == pytest.approx(700 * math.exp(-2 * k / C * D), rel=1e-5)


def test_melting_caps_the_peak_and_conserves_energy(bed):
    path = path_over(bed, speed=0.5)
    plain = porosim.solver("thermal", path=path).run(bed, ["laser", "conduction"])
    melt = porosim.solver("thermal", path=path).run(bed, ["laser", "conduction", "melting"])
    assert float(melt["peak_temperature"].max()) < float(plain["peak_temperature"].max())
    f = melt["melt_fraction"].values
    assert f.min() >= 0 and f.max() <= 1 and float(melt["peak_melt_fraction"].max()) > 0
    assert abs(float(melt["energy_residual"][-1])) < 1e-12
    assert float(melt["absorbed_energy"][-1]) == pytest.approx(float(plain["absorbed_energy"][-1]))


def test_radiation_loses_energy_and_closes_budget(bed):
    ds = porosim.solver("thermal", path=path_over(bed)).run(bed, ["laser", "conduction", "radiation"])
    assert float(ds["radiated_energy"][-1]) > 0
    assert abs(float(ds["energy_residual"][-1])) < 1e-12


def test_explicit_default_step_and_refusal(bed):
    s = porosim.solver("thermal", path=path_over(bed, speed=4.0), integrator="explicit")
    ds = s.run(bed, ["laser", "conduction", "convection"])
    assert float(ds["time_step"]) <= float(ds["monotone_limit"])
    impl = porosim.solver("thermal", path=path_over(bed, speed=4.0), integrator="crank-nicolson",
                          dt=float(ds["time_step"])).run(bed, ["laser", "conduction", "convection"])
    np.testing.assert_allclose(ds["temperature"].values, impl["temperature"].values, rtol=2e-2)
    with pytest.raises(ParameterError, match="dt="):
        porosim.solver("thermal", path=path_over(bed), integrator="explicit", dt=1e-4).run(
            bed, ["laser", "conduction"])


def test_fixed_spheres_and_cg_solver(bed):
    z = bed.positions[:, 2]
    base = np.flatnonzero(z < z.mean())
    a = porosim.solver("thermal", path=path_over(bed), fixed_spheres=base).run(bed, ["laser", "conduction"])
    b = porosim.solver("thermal", path=path_over(bed), fixed_spheres=base, linear_solver="cg").run(
        bed, ["laser", "conduction"])
    np.testing.assert_allclose(a["temperature"].values, b["temperature"].values, rtol=1e-9)
    assert np.all(a["temperature"].values[:, base] == 300.0)
    assert float(a["boundary_energy"][-1]) > 0
    assert abs(float(a["energy_residual"][-1])) < 1e-12


def raster_scene(bed, bed_file, effects, thermal, tail=""):
    """A scene file's text: ``bed`` read from ``bed_file``, the thermal solver's options
    ``thermal`` (TOML lines) and a raster over the bed's middle."""
    lo, hi = bed.domain.bounds
    c = 0.5 * (lo + hi)
    return f"""
[packing]
file = "{bed_file}"
[scene]
effects = {effects!r}
[thermal]
{thermal}
[thermal.path.raster]
center = [{c[0]}, {c[1]}]
side = "120 um"
hatch = "50 um"
speed = 1.0
{tail}"""


def test_scene_file_with_a_raster_path(tmp_path, bed):
    bed.write(tmp_path / "bed.nc")
    toml = raster_scene(bed, tmp_path / "bed.nc", ["laser", "conduction", "bonding"],
                        'integrator = "crank-nicolson"\noutput_times = 5')
    scene = porosim.Scene.from_toml(toml)
    ds = scene.run()
    assert ds.sizes["time"] == 5 and ds.sizes["bond"] > 0
    assert ds.attrs["integrator"] == "crank-nicolson"


def test_plan_lists_only_requested_terms():
    s = porosim.solver("thermal")
    terms = " ".join(s.plan(["conduction"]))
    assert "conduction" in terms and "laser" not in terms and "convection" not in terms
    assert "laser source" in " ".join(s.plan(["laser", "bonding"]))


def test_bed_with_a_one_micron_sphere_runs_through_the_solver(bed):
    top = int(np.argmax(bed.positions[:, 2]))
    tiny = bed.positions[top] + [0.0, 0.0, bed.radii[top] + 1e-6]
    p = porosim.Packing(positions=np.vstack([bed.positions, tiny]), radii=np.append(bed.radii, 1e-6),
                        domain=porosim.domain("box", lengths=bed.domain.lengths + [0, 0, 4e-6]),
                        info={"contact_tolerance": bed.info["contact_tolerance"]})
    path = LaserPath([[bed.positions[top, 0] - 1e-4, bed.positions[top, 1]],
                      [bed.positions[top, 0] + 1e-4, bed.positions[top, 1]]], speed=2.0)
    impl = porosim.solver("thermal", path=path).run(p, ["laser", "conduction", "convection"])
    expl = porosim.solver("thermal", path=path, integrator="explicit").run(p, ["laser", "conduction", "convection"])
    assert float(expl["monotone_limit"]) < 1e-7     # set by the 1 um sphere (r_min^3)
    for ds in (impl, expl):
        T = ds["temperature"].values
        assert np.all(np.isfinite(T)) and T.min() >= 300 - 1e-9
        assert float(ds["peak_temperature"][-1]) > 1000   # the tiny sphere is heated too
    np.testing.assert_allclose(impl["temperature"][-1], expl["temperature"][-1], rtol=0.05)


def test_time_step_study_with_porosim_study(bed):
    study = pytest.importorskip("porosim.study")
    case = study.SolverCase("thermal", bed, params={"path": path_over(bed), "integrator": "crank-nicolson"},
                            effects=["laser", "conduction"], outputs=("max_temperature", "mean_temperature"))
    ds = study.sweep(case, knobs={"dt": [2e-5, 1e-5, 5e-6]}, reference={"dt": 5e-6})
    assert int(ds.attrs["cases_failed"]) == 0
    err = ds["error"].values.ravel()
    assert err[0] >= err[1] >= err[2] == 0.0


def test_bad_run_inputs_are_parameter_errors(bed):
    p = bed.copy()
    p.arrays["temperature"] = np.full(len(bed), np.nan)
    with pytest.raises(ParameterError, match="initial temperatures"):
        porosim.solver("thermal", duration=1e-4).run(p, ["conduction"])
    with pytest.raises(ParameterError, match="fixed_spheres"):
        porosim.solver("thermal", duration=1e-4, fixed_spheres=np.ones(len(bed), bool)).run(bed, ["conduction"])
    with pytest.raises(ParameterError, match="duration"):
        porosim.solver("thermal").run(bed, ["conduction"])
    with pytest.raises(ParameterError, match="contact_tolerance"):
        porosim.solver("thermal", contact_tolerance="big")


from hypothesis import given, settings
from hypothesis import strategies as st

EFFECT_SETS = st.lists(st.sampled_from(["conduction", "convection", "radiation", "bonding", "melting"]),
                       unique=True).map(lambda e: ["laser"] + e)


@given(nx=st.integers(2, 6), nz=st.integers(1, 2), seed=st.integers(0, 1000), effects=EFFECT_SETS,
       integrator=st.sampled_from(["backward-euler", "crank-nicolson", "explicit"]),
       model=st.sampled_from(["seed", "conserving"]), selection=st.sampled_from(["centre", "visible"]))
@settings(max_examples=15)
def test_random_scenes_keep_their_invariants(nx, nz, seed, effects, integrator, model, selection):
    p = lattice_bed(nx, nx, nz, spacing=20e-6, seed=seed, jitter=0.5,
                    radii=lambda n, rng: rng.uniform(0.6, 1.0, n) * 10e-6)
    lo, hi = p.domain.bounds
    path = LaserPath([[lo[0], 0.5 * (lo[1] + hi[1])], [hi[0], 0.5 * (lo[1] + hi[1])]], speed=2.0)
    ds = porosim.solver("thermal", path=path, integrator=integrator, laser_model=model,
                        beam_selection=selection, output_times=9).run(p, effects)
    T = ds["temperature"].values
    assert np.all(np.isfinite(T)) and T.min() >= 300 - 1e-6
    assert np.all(ds["peak_temperature"].values >= T.max(axis=0) - 1e-9)
    scale = max(float(ds["absorbed_energy"][-1]), 1e-300)
    assert abs(float(ds["energy_residual"][-1])) <= 1e-9 * scale
    if "bonding" in effects and ds.sizes["bond"]:
        pairs = set(zip(*[a.tolist() for a in p.contact_pairs()[:2]]))
        assert all((a, b) in pairs for a, b in zip(ds["bond_i"].values, ds["bond_j"].values))
    if "melting" in effects:
        f = ds["melt_fraction"].values
        assert f.min() >= 0 and f.max() <= 1


@pytest.mark.parametrize("integrator", ["explicit", "backward-euler"])
def test_progress_bar_gives_the_same_result(bed, integrator):
    s = porosim.solver("thermal", path=path_over(bed, speed=4.0), integrator=integrator)
    a = s.run(bed, ["laser", "conduction"])
    b = s.run(bed, ["laser", "conduction"], progress=True)
    np.testing.assert_allclose(a["temperature"].values, b["temperature"].values, rtol=1e-12)


def test_dataset_merges_with_a_grid_dataset(bed):
    """A scene asking for flow and laser merges the LBM grid (x, y, z) with the spheres."""
    import xarray as xr
    ds = porosim.solver("thermal", path=path_over(bed), output_times=3).run(bed, ["laser"])
    grid = xr.Dataset({"pressure": (("z", "y", "x"), np.zeros((2, 3, 4)))},
                      coords={"x": np.arange(4.0), "y": np.arange(3.0), "z": np.arange(2.0)})
    merged = xr.merge([ds, grid], combine_attrs="drop")
    assert merged["temperature"].dims == ("time", "sphere")
    assert "sphere_x" in merged.coords


def test_scene_with_flow_and_laser_merges():
    if "lbm" not in porosim.available("solvers"):
        pytest.skip("lbm plugin not installed")
    p = lattice_bed(6, 6, 3, spacing=28e-6)
    lo, hi = p.domain.bounds
    scene = porosim.Scene(p, effects=["flow", "laser", "conduction"], lbm={"resolution": 24},
                          thermal={"path": raster((0.5 * (lo + hi))[:2], 6e-5, 3e-5, 1.0), "output_times": 3})
    ds = scene.run()
    assert float(ds["permeability"]) > 0
    assert ds["temperature"].dims == ("time", "sphere") and float(ds["max_temperature"]) > 300


def test_scene_output_vtp_carries_the_per_sphere_results(tmp_path, bed):
    """``[output] formats = ["vtp"]``: the packing for ParaView with thermal's per-sphere
    results as point data (thermal writes no other format: "vti" is refused)."""
    from porosim.cli import main
    bed.write(tmp_path / "bed.nc")
    scene = raster_scene(bed, "bed.nc", ["laser", "conduction"], "output_times = 3",
                         '[output]\nformats = ["vtp"]\n')
    (tmp_path / "s.toml").write_text(scene)
    assert main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "-q"]) == 0
    ds = porosim.open_result(tmp_path / "out" / "result.nc")
    back = porosim.Packing.read(tmp_path / "out" / "packing.vtp")
    np.testing.assert_array_equal(back.arrays["peak_temperature"], ds["peak_temperature"].values)
    assert back.arrays["peak_temperature"].max() > 300.0
    (tmp_path / "v.toml").write_text(scene.replace('formats = ["vtp"]', 'formats = ["vti"]'))
    assert main(["run", str(tmp_path / "v.toml"), "-o", str(tmp_path / "o2"), "-q"]) == 2
