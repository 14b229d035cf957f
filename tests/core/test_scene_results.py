"""Issue 15 item 3: a scene's merged result keeps every variable's CF attributes.

Merging the Datasets of several solvers once dropped every attribute (``units`` and
``long_name`` of permeability, temperature, x ...). Every variable of every multi-solver
result must carry the attributes it has in its own solver's result, and the global
attributes must say what ran.
"""

import warnings

import pytest

import porosim
from porosim_thermal.beds import lattice_bed

LBM = {"resolution": 12, "max_steps": 3000}
THERMAL = {"duration": 2e-5, "output_times": 3}
SCENES = [
    ["flow", "conduction"],
    ["flow", "conduction", "bonding"],
    ["flow", "laser", "convection", "radiation"],
    ["laser", "flow", "conduction", "convection", "bonding"],
    ["conduction", "bonding"],          # one solver: its own Dataset, attributes untouched
]


@pytest.fixture(scope="module")
def bed():
    return lattice_bed(3, 3, 2, spacing=28e-6)


@pytest.fixture(scope="module")
def solo(bed):
    """Each solver's own result for every effect set of SCENES, by solver and effects."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for effects in SCENES:
            flow = [e for e in effects if e == "flow"]
            heat = tuple(e for e in effects if e != "flow")
            if flow:
                out["lbm", ("flow",)] = porosim.solver("lbm", **LBM).run(bed, ["flow"])
            if heat:
                out["thermal", heat] = porosim.solver("thermal", **THERMAL).run(bed, list(heat))
    return out


@pytest.mark.parametrize("effects", SCENES, ids=["+".join(e) for e in SCENES])
def test_every_variable_keeps_its_attributes(bed, solo, effects):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = porosim.Scene(bed, effects=effects, lbm=LBM, thermal=THERMAL)
        ds = scene.run()
    heat = tuple(e for e in effects if e != "flow")
    parts = [solo["lbm", ("flow",)] if name == "lbm" else solo["thermal", heat]
             for name in scene.plan().solvers]
    expected = {}
    for part in parts:
        for name, var in part.variables.items():
            expected.setdefault(name, var.attrs)
    assert set(ds.variables) == set(expected)
    for name, var in ds.variables.items():
        assert "long_name" in var.attrs, name
        if var.dtype.kind in "biufc":
            assert "units" in var.attrs, name
        assert var.attrs == expected[name], name
    for key in ("permeability", "temperature") if len(parts) == 2 else ():
        assert ds[key].attrs["units"] == {"permeability": "m2", "temperature": "K"}[key]
    solvers = [p.attrs["solver"] for p in parts]
    assert ds.attrs["solver"] == ",".join(solvers)
    assert ds.attrs["scene_effects"] == ",".join(effects)
    assert set(ds.attrs["effects"].split(",")) == set(effects)
    assert ds.attrs["porosim_version"] == porosim.__version__
    if len(parts) == 2:
        assert ds.attrs["wall_time"] == pytest.approx(sum(ds.attrs[f"{s}:wall_time"] for s in solvers))
        for s in solvers:
            assert ds.attrs[f"{s}:solver"] == s and f"{s}:parameters" in ds.attrs


def test_merged_result_round_trips_through_a_file_with_its_attributes(bed, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = porosim.Scene(bed, effects=["flow", "conduction"], lbm=LBM, thermal=THERMAL).run()
    porosim.write_result(ds, tmp_path / "r.nc")
    back = porosim.open_result(tmp_path / "r.nc")
    for name in ("permeability", "temperature", "x", "sphere"):
        assert back[name].attrs["units"] == ds[name].attrs["units"]
        assert back[name].attrs["long_name"] == ds[name].attrs["long_name"]
