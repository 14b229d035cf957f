"""The ``lbm`` solver through porosim's registry: validation against published drag of
sphere arrays, the drives, outputs and failure modes."""

import numpy as np
import pytest

import porosim
from porosim import units
from porosim.errors import ConvergenceError, ParameterError

from porosim_lbm.reference import ZICK_HOMSY_SC, kozeny_carman, sc_permeability

L = 100 * units.um


def sc_array(c):
    """One sphere at the centre of a periodic cube: the simple cubic array of solid
    fraction c."""
    a = L * (3 * c / (4 * np.pi)) ** (1 / 3)
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    return porosim.Packing(positions=[[L / 2] * 3], radii=[a], domain=cell), a


def test_registry_and_effects():
    assert "lbm" in porosim.available("solvers")
    s = porosim.solver("lbm", resolution=8)
    assert s.name == "lbm"
    assert set(s.effects["flow"]) >= {"permeability", "porosity", "velocity", "pressure"}


@pytest.mark.parametrize("kw", [dict(resolution=2), dict(axis="w"), dict(collision="mrt"),
                                dict(tau=0.5), dict(precision="float16"), dict(boundary="x"),
                                dict(tolerance=0), dict(threads=0), dict(drive="wind")])
def test_bad_parameters_name_themselves(kw):
    with pytest.raises(ParameterError, match=list(kw)[0]):
        porosim.solver("lbm", **kw)


# Zick & Homsy (1982) Table 2, K to 3-4 digits.  Interpolated bounce-back (CLI) at 24
# cells across the cube (17.9-24 cells per diameter): measured errors -0.4 % (0.216),
# +0.5 % (0.343), +0.3 % (0.45), +0.1 % (0.5236).  Target 1 %.
@pytest.mark.parametrize("c", [0.216, 0.343, 0.45, 0.5236])
def test_simple_cubic_array_within_one_percent(c):
    packing, a = sc_array(c)
    ds = porosim.solver("lbm", resolution=24, tau=1.5, tolerance=1e-6).run(packing)
    assert ds.attrs["converged"] == 1
    assert ds.attrs["drive"] == "force"
    k_ref = sc_permeability(c, L)
    assert abs(float(ds["permeability"]) / k_ref - 1) < 0.01


def test_halfway_staircase_is_worse_and_trt_tau_independent():
    # Half-way bounce-back on the staircase sphere: a few per cent off at 16 cells across;
    # with TRT the steady permeability is the same for every tau (to 1e-6 here, limited
    # by the convergence tolerance 1e-10).
    packing, a = sc_array(0.216)
    ks = []
    for tau in (0.6, 1.0, 1.5):
        ds = porosim.solver("lbm", resolution=16, tau=tau, boundary="halfway",
                            tolerance=1e-10).run(packing)
        ks.append(float(ds["permeability"]))
    assert max(ks) / min(ks) - 1 < 1e-6
    assert abs(ks[0] / sc_permeability(0.216, L) - 1) > 0.01


def test_cli_tau_independent_bouzidi_not():
    packing, a = sc_array(0.216)
    k = {}
    for boundary in ("cli", "bouzidi"):
        for tau in (0.8, 1.5):
            ds = porosim.solver("lbm", resolution=16, tau=tau, boundary=boundary,
                                tolerance=1e-9).run(packing)
            k[boundary, tau] = float(ds["permeability"])
    assert abs(k["cli", 0.8] / k["cli", 1.5] - 1) < 1e-6
    assert abs(k["bouzidi", 0.8] / k["bouzidi", 1.5] - 1) > 1e-3


def test_axis_choice_is_symmetric_and_fields_are_physical():
    packing, a = sc_array(0.216)
    out = {}
    for axis in ("x", "y", "z"):
        s = porosim.solver("lbm", resolution=12, axis=axis, tau=1.5, tolerance=1e-7)
        out[axis] = s.run(packing)
    ks = [float(out[a]["permeability"]) for a in "xyz"]
    assert np.ptp(ks) / ks[0] < 1e-9
    ds = out["x"]
    u = ds["velocity"]
    assert u.dims == ("component", "z", "y", "x")
    assert ds["x"].attrs["units"] == "m" and ds["pressure"].attrs["units"] == "Pa"
    for name in ("permeability", "porosity", "velocity", "pressure", "tortuosity"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
    # Darcy: superficial velocity = k G / mu for the solver's pressure gradient
    s = porosim.solver("lbm")
    q = float(u.sel(component="x").mean())
    assert q == pytest.approx(ks[0] * s.pressure_gradient / s.viscosity, rel=1e-6)
    assert float(ds["tortuosity"]) > 1
    assert ds["permeability_history"].dims == ("step",)
    assert ds.attrs["steps"] == int(ds["step"][-1])
    assert 0 < float(ds["porosity"]) < 1


def test_pressure_drive_matches_force_drive_in_a_duct():
    # An empty walled box: a square duct.  The paper's set-up (pressure inlet/outlet,
    # walls on the side faces, buffer layers) gives the duct's permeability, as does the
    # body force on the same duct made periodic along the flow.
    H = 12 * units.um
    box = porosim.domain("box", lengths=(H, H, 2 * H))
    empty = porosim.Packing(positions=np.zeros((0, 3)), radii=np.zeros(0), domain=box)
    kp = float(porosim.solver("lbm", resolution=24, tolerance=1e-8).run(empty)["permeability"])
    per = porosim.domain("box", lengths=(H, H, 2 * H), periodic=(False, False, True))
    empty_p = porosim.Packing(positions=np.zeros((0, 3)), radii=np.zeros(0), domain=per)
    ds = porosim.solver("lbm", resolution=24, tolerance=1e-10).run(empty_p)
    kf = float(ds["permeability"])
    assert ds.attrs["drive"] == "force"
    assert abs(kp / kf - 1) < 2e-3
    # the fields are scaled to the requested mean pressure gradient in both drives
    s = porosim.solver("lbm")
    for d, k in ((ds, kf), (porosim.solver("lbm", resolution=24, tolerance=1e-8).run(empty), kp)):
        q = float(d["velocity"].sel(component="z").mean())
        assert q == pytest.approx(k * s.pressure_gradient / s.viscosity, rel=1e-6)


def test_disconnected_pores_give_zero_with_warning():
    # A sphere that fills the cross-section of a walled box blocks all flow along z.
    box = porosim.domain("box", lengths=(L, L, L))
    p = porosim.Packing(positions=[[L / 2] * 3], radii=[0.75 * L], domain=box)
    with pytest.warns(UserWarning, match="no connected path"):
        ds = porosim.solver("lbm", resolution=8).run(p)
    assert float(ds["permeability"]) == 0.0
    assert np.all(ds["velocity"].values == 0)


def test_not_converged_warns_and_flags():
    packing, a = sc_array(0.216)
    with pytest.warns(UserWarning, match="not converged"):
        ds = porosim.solver("lbm", resolution=12, max_steps=100, tolerance=1e-12).run(packing)
    assert ds.attrs["converged"] == 0


def test_divergence_is_a_convergence_error():
    packing, a = sc_array(0.216)
    s = porosim.solver("lbm", resolution=12, collision="bgk", tau=0.5000001,
                       equilibrium="navier-stokes", reynolds=1e6, max_steps=20000)
    with pytest.raises(ConvergenceError, match="diverged"):
        s.run(packing)


def test_random_bed_within_kozeny_carman_band():
    rng = np.random.default_rng(0)
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    r = 12 * units.um
    pos = []
    while len(pos) < 40:  # random sequential addition, periodic minimum image
        x = rng.random(3) * L
        if all(np.linalg.norm((x - y + L / 2) % L - L / 2) > 2 * r for y in pos):
            pos.append(x)
    p = porosim.Packing(positions=pos, radii=[r] * len(pos), domain=cell)
    ds = porosim.solver("lbm", resolution=24, tau=1.5, tolerance=1e-4).run(p)
    k = float(ds["permeability"])
    k_kc = kozeny_carman(1 - p.volume_fraction, 2 * r)
    assert 0.3 < k / k_kc < 3  # a plausibility band, not a validation


def test_float32_and_dense_kernel_agree():
    packing, a = sc_array(0.343)
    ref = float(porosim.solver("lbm", resolution=12, tau=1.5, tolerance=1e-8).run(packing)["permeability"])
    f32 = float(porosim.solver("lbm", resolution=12, tau=1.5, tolerance=1e-6,
                               precision="float32").run(packing)["permeability"])
    dense = float(porosim.solver("lbm", resolution=12, tau=1.5, tolerance=1e-8,
                                 kernel="dense").run(packing)["permeability"])
    assert abs(f32 / ref - 1) < 1e-4
    assert dense == ref


def test_reference_table():
    # the dilute series of Sangani & Acrivos (1982) reproduces Zick & Homsy's table
    from porosim_lbm.reference import sangani_acrivos_dilute
    for c in (0.027, 0.064):
        assert sangani_acrivos_dilute(c) == pytest.approx(ZICK_HOMSY_SC[c], rel=2e-3)


def test_vti_file_and_progress_bar(tmp_path, capsys):
    from porosim_lbm.vtk import write_vti
    packing, a = sc_array(0.343)
    ds = porosim.solver("lbm", resolution=8, tau=1.5).run(packing, progress=True)
    err = capsys.readouterr().err
    assert "k=" in err  # tqdm shows the current permeability
    path = write_vti(ds, tmp_path / "flow.vti")
    raw = path.read_bytes()
    head = raw[: raw.index(b"<AppendedData")].decode()
    assert 'WholeExtent="0 8 0 8 0 8"' in head and 'Name="velocity"' in head
    n = 8 ** 3
    assert len(raw) > (8 + 8 * n) + (8 + 24 * n) + (8 + n)


def test_parallel_vti_pieces_are_the_image(tmp_path):
    # three slabs along z, read back by VTK as one image equal to the single .vti; the
    # pieces' point extents share their boundary planes (cell data)
    pv = pytest.importorskip("pyvista")
    from porosim_lbm.vtk import write_pvti, write_vti
    packing, a = sc_array(0.343)
    ds = porosim.solver("lbm", resolution=8, tau=1.5).run(packing)
    one = pv.read(write_vti(ds, tmp_path / "flow.vti"))
    index = write_pvti(ds, tmp_path / "flow.pvti", pieces=3)
    text = index.read_text()
    assert 'Extent="0 8 0 8 0 3" Source="flow/flow_0.vti"' in text
    assert 'Extent="0 8 0 8 3 5" Source="flow/flow_1.vti"' in text
    assert 'Extent="0 8 0 8 5 8" Source="flow/flow_2.vti"' in text
    par = pv.read(index)
    assert par.dimensions == one.dimensions and par.origin == one.origin
    for name in ("pressure", "velocity", "solid"):
        assert np.array_equal(par.cell_data[name], one.cell_data[name], equal_nan=True), name
    assert sorted(p.name for p in (tmp_path / "flow").iterdir()) == [f"flow_{i}.vti" for i in range(3)]
    with pytest.raises(porosim.WriteError, match="no piece and no index"):
        write_pvti(ds, tmp_path / "no-such-folder" / "flow.pvti")
    with pytest.raises(porosim.ParameterError, match="pieces=9 is invalid"):
        write_pvti(ds, tmp_path / "flow.pvti", pieces=9)


def test_result_round_trips_through_netcdf(tmp_path):
    packing, a = sc_array(0.343)
    ds = porosim.solver("lbm", resolution=8, tau=1.5).run(packing)
    porosim.write_result(ds, tmp_path / "r.nc")
    back = porosim.open_result(tmp_path / "r.nc")
    assert float(back["permeability"]) == float(ds["permeability"])
    assert back.attrs["converged"] == ds.attrs["converged"]


def test_scene_runs_flow():
    packing, a = sc_array(0.343)
    scene = porosim.Scene(packing, effects=["flow"], lbm={"resolution": 8, "tau": 1.5})
    ds = scene.run()
    assert float(ds["permeability"]) > 0


def test_navier_stokes_equilibrium_and_paper_criterion():
    # In the Darcy regime (pore Re 0.01) the paper's quadratic equilibrium gives the Stokes
    # answer; the paper's stopping rule converges; two threads give one thread's numbers.
    packing, a = sc_array(0.343)
    base = dict(resolution=12, tau=1.5)
    k_stokes = float(porosim.solver("lbm", tolerance=1e-8, **base).run(packing)["permeability"])
    ds = porosim.solver("lbm", tolerance=1e-8, equilibrium="navier-stokes", **base).run(packing)
    assert float(ds["permeability"]) == pytest.approx(k_stokes, rel=1e-4)
    assert ds.attrs["lattice_reynolds"] < 0.05
    paper = porosim.solver("lbm", criterion="paper", tolerance=1e-4, collision="bgk",
                           tau=1.0, resolution=12).run(packing)
    assert paper.attrs["converged"] == 1 and float(paper["permeability"]) > 0


def test_porosim_study_sweeps_resolution_and_boundary():
    packing, a = sc_array(0.343)
    case = porosim.study.SolverCase("lbm", packing, params={"tau": 1.5, "tolerance": 1e-6},
                                    outputs=("permeability",))
    ds = porosim.study.sweep(case, knobs={"resolution": [8, 16], "boundary": ["halfway", "cli"]},
                             reference=sc_permeability(0.343, L), target="permeability",
                             progress=False)
    assert (ds["status"] == 1).all()
    err = ds["error"].sel(seed=0)
    assert float(err.sel(resolution=16, boundary="cli")) < 0.01


def test_inertia_is_flagged():
    packing, a = sc_array(0.343)
    with pytest.warns(UserWarning, match="beyond the Darcy regime"):
        ds = porosim.solver("lbm", resolution=8, tau=0.55, equilibrium="navier-stokes",
                            reynolds=5.0, tolerance=1e-4).run(packing)
    assert ds.attrs["lattice_reynolds"] > 0.1


def test_scene_output_vti_is_the_fields_image(tmp_path):
    """``[output] formats = ["vtp", "vti"]`` in a scene file: the packing and the flow
    fields for ParaView, the image's cells those of the result (read back with PyVista
    when it is installed)."""
    from porosim.cli import main
    packing, a = sc_array(0.343)
    packing.write(tmp_path / "bed.nc")
    (tmp_path / "s.toml").write_text('[packing]\nfile = "bed.nc"\n[scene]\neffects = ["flow"]\n'
                                     '[lbm]\nresolution = 8\ntau = 1.5\n'
                                     '[output]\nformats = ["vtp", "vti"]\n')
    assert main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "-q"]) == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["packing.nc", "packing.vtp", "result.nc",
                                                     "result.vti"]
    ds = porosim.open_result(out / "result.nc")
    assert b'<ImageData WholeExtent="0 8 0 8 0 8"' in (out / "result.vti").read_bytes()[:400]
    pv = pytest.importorskip("pyvista")
    img = pv.read(out / "result.vti")
    np.testing.assert_array_equal(img.cell_data["pressure"],
                                  ds["pressure"].values.ravel().astype(img.cell_data["pressure"].dtype))
