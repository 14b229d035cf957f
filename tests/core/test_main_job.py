"""The main job: the default scene is the paper's filter on dense beds, and it runs end to end
(here shrunk: a smaller cube and a coarse lattice, the same tables otherwise)."""
from importlib.resources import files

import numpy as np
import pytest

import porosim
from porosim.cli import DEFAULT_SCENE, main
from porosim.config import expand_variants
from porosim.config import load_toml


def _default():
    return load_toml((files("porosim") / "data" / DEFAULT_SCENE).read_text())


def test_default_scene_is_the_paper_filter_on_dense_beds():
    cases = dict(expand_variants(_default()))
    dense = {l: c for l, c in cases.items() if c["packing"]["packer"] == "dense"}
    fractions = sorted(c["packing"]["params"]["volume_fraction"] for c in dense.values())
    assert fractions == [0.55, 0.57, 0.61, 0.63]                    # Figure 9
    table5 = {l: c for l, c in cases.items() if c["packing"]["packer"] == "grid-compact"}
    assert {c["packing"]["params"]["density"]["name"] for c in table5.values()} == {
        "uniform", "normal", "exponential"}
    for c in table5.values():
        assert c["packing"]["params"]["base"]["name"] == "dense"
        assert c["reference"]["permeability"] > 0
    for c in cases.values():
        assert c["lbm"]["axis"] == "z" and c["lbm"]["drive"] == "pressure"
        assert c["lbm"]["tolerance"] == 1e-4                          # the paper's
        # tau only sets the steps (TRT): small for the dense beds, large for the dilute ones,
        # never below the solver's slow-convergence threshold
        assert c["lbm"]["tau"] == (0.6 if c in dense.values() else 1.5)


def test_table5_fraction_is_the_largest_all_three_densities_reach():
    # the exponential density (rate 2 /mm over 4.5 mm) peaks at 9x its mean: on a 0.63 bed
    # the filter reaches at most 0.07, and the scene asks for just below that
    cases = dict(expand_variants(_default()))
    c = cases["exponential (Table 5)"]
    alpha = c["packing"]["params"]["volume_fraction"]
    base = c["packing"]["params"]["base"]["volume_fraction"]
    L, rate = 4.5, 2.0
    peak = rate * L / (1 - np.exp(-rate * L))
    assert alpha < base / peak < alpha * 1.05


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    text = (files("porosim") / "data" / DEFAULT_SCENE).read_text()
    text = text.replace('lengths = ["4.5 mm", "4.5 mm", "4.5 mm"]',
                        'lengths = ["3 mm", "3 mm", "3 mm"]')
    text = text.replace("resolution = 48", "resolution = 16").replace("tolerance = 1e-4",
                                                                      "tolerance = 1e-3")
    assert "3 mm" in text and "resolution = 16" in text
    tmp = tmp_path_factory.mktemp("main")
    (tmp / "scene.toml").write_text(text)
    assert main(["run", str(tmp / "scene.toml"), "-o", str(tmp / "out"), "-q"]) == 0
    return tmp / "out"


def test_main_job_writes_the_plots_and_the_summary(small_run):
    for name in ("permeability.png", "bed.png", "densest_flow_slice.png", "summary.md", "summary.nc"):
        assert (small_run / name).stat().st_size > 0
    s = porosim.open_result(small_run / "summary.nc")
    labels = list(s["variant"].values)
    assert len(labels) == 7
    vf = s["volume_fraction"].values
    assert np.all(np.abs(vf[:4] - [0.55, 0.57, 0.61, 0.63]) < 0.03)   # smaller cube: coarser counts
    assert np.all(np.abs(vf[4:] - 0.069) < 0.02)
    # Kozeny-Carman beside the LBM, falling with the solid fraction
    kc = s["kozeny_carman"].values
    assert np.all(np.diff(kc[:4]) < 0) and np.all(kc > 0)
    assert np.all(s["permeability"].values >= 0)
    assert "kozeny_carman" in (small_run / "summary.md").read_text()
