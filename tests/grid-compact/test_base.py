"""grid-compact's ``base``: Algorithm 3 filtering the bed of another registered packer."""
import re

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings, strategies as st
from scipy.spatial import cKDTree

import porosim
from porosim import units
from porosim.errors import PackingError, ParameterError

mm = units.mm
BOX = porosim.domain("box", lengths=(1.2 * mm,) * 3)
RADII = porosim.distribution("uniform", low=50 * units.um, high=80 * units.um)
#: a dense base below jamming (fast); jamming itself is the dense plugin's tests' business
BASE = {"name": "dense", "volume_fraction": 0.55}


def _no_overlap(p):
    if len(p) < 2:
        return True
    tree = cKDTree(p.positions)
    i, j = tree.query_pairs(2 * p.radii.max(), output_type="ndarray").T
    d = np.linalg.norm(p.positions[i] - p.positions[j], axis=1)
    return bool(np.all(d >= (p.radii[i] + p.radii[j]) * (1 - 1e-6)))


@pytest.fixture(scope="module")
def dense_bed():
    """The dense bed that BASE names (same seed, same random stream)."""
    return porosim.packer("dense", volume_fraction=0.55).pack(BOX, RADII,
                                                              seed=np.random.default_rng(3))


@pytest.mark.parametrize("base", [BASE, porosim.packer("dense", volume_fraction=0.55)])
def test_every_form_of_base_filters_the_same_dense_bed(base, dense_bed):
    p = porosim.packer("grid-compact", volume_fraction=0.4, base=base).pack(BOX, RADII, seed=3)
    assert p.info["base"]["packer"] == "dense"
    assert p.info["compact_count"] == len(dense_bed)
    assert p.info["compact_fraction"] == pytest.approx(dense_bed.volume_fraction, rel=1e-12)
    # the kept spheres are a subset of the base bed
    tree = cKDTree(dense_bed.positions)
    dist, idx = tree.query(p.positions)
    assert dist.max() == 0.0 and len(set(idx)) == len(p)
    assert abs(p.volume_fraction - 0.4) < 0.01
    assert _no_overlap(p) and np.all(BOX.contains(p.positions, p.radii))


def test_base_options_reach_the_base_packer():
    pk = porosim.packer("grid-compact", volume_fraction=0.3,
                        base={"name": "dense", "volume_fraction": 0.5})
    p = pk.pack(BOX, RADII, seed=1)
    assert p.info["base"]["parameters"]["volume_fraction"] == 0.5
    assert abs(p.info["compact_fraction"] - 0.5) <= 0.002 + 4.2 * (80e-6) ** 3 / BOX.volume
    assert abs(p.volume_fraction - 0.3) < 0.01
    assert pk.get_params()["base"] == {"name": "dense", "volume_fraction": 0.5}


def test_base_none_is_the_own_compaction():
    a = porosim.packer("grid-compact", volume_fraction=0.2).pack(BOX, RADII, seed=2)
    b = porosim.packer("grid-compact", volume_fraction=0.2, base=None).pack(BOX, RADII, seed=2)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.info["base"] is None and "grid_shape" in a.info


def test_the_name_alone_is_the_jammed_dense_bed():
    pk = porosim.packer("grid-compact", base="dense")     # no target: the base bed itself
    p = pk.pack(porosim.domain("box", lengths=(0.8 * mm,) * 3), RADII, seed=0)
    assert p.info["base"]["parameters"]["volume_fraction"] is None
    assert p.volume_fraction > 0.5 and _no_overlap(p)


def test_a_dense_base_reaches_fractions_the_own_compaction_cannot():
    with pytest.raises(PackingError):
        porosim.packer("grid-compact", volume_fraction=0.5).pack(BOX, RADII, seed=0)
    p = porosim.packer("grid-compact", volume_fraction=0.5, base=BASE).pack(BOX, RADII, seed=0)
    assert abs(p.volume_fraction - 0.5) < 0.01 and _no_overlap(p)


def test_the_normal_density_on_a_dense_base_is_limited_by_its_peak_to_mean_ratio():
    box = porosim.domain("box", lengths=(2.4 * mm, 1.2 * mm, 1.2 * mm))
    d = porosim.density("normal", axis="x", mean=1.2 * mm, std=0.3 * mm)
    pk = porosim.packer("grid-compact", volume_fraction=0.45, density=d, base=BASE)
    with pytest.raises(PackingError) as exc:
        pk.pack(box, RADII, seed=0)
    msg = str(exc.value)
    assert "dense base bed" in msg and "peak-to-mean ratio" in msg
    phi = float(re.search(r"fraction (0\.[0-9]+) over", msg).group(1))
    ratio = float(re.search(r"f_max v = ([0-9.]+)", msg).group(1))
    best = float(re.search(r"largest achievable volume_fraction = ([0-9.e-]+)", msg).group(1))
    # the error's numbers: the base bed, the density's peak (about L / (sd sqrt(2 pi)) = 3.2)
    assert abs(phi - 0.55) < 0.003 and 2.8 < ratio < 3.3
    assert best == pytest.approx(phi / ratio, rel=0.02)        # no radius de-biasing here
    p = porosim.packer("grid-compact", volume_fraction=0.9 * best, density=d,
                       base=BASE).pack(box, RADII, seed=0)
    assert p.volume_fraction == pytest.approx(0.9 * best, rel=0.03)
    # the centres follow the density: more in the middle third than in the outer thirds
    x = p.positions[:, 0] / box.lengths[0]
    mid = np.count_nonzero((x > 1 / 3) & (x < 2 / 3))
    assert mid > 2 * (len(x) - mid)
    assert p.info["density_peak_to_mean"] == pytest.approx(ratio, rel=0.01)


@settings(max_examples=5)
@given(seed=st.integers(0, 2**16), fraction=st.floats(0.05, 0.5))
def test_on_a_dense_base_inside_no_overlaps_same_seed_same_bed(seed, fraction):
    pk = porosim.packer("grid-compact", volume_fraction=fraction, base=BASE)
    a = pk.pack(BOX, RADII, seed=seed)
    assert np.all(BOX.contains(a.positions, a.radii)) and _no_overlap(a)
    assert abs(a.volume_fraction - fraction) < 0.01
    np.testing.assert_array_equal(a.positions, pk.pack(BOX, RADII, seed=seed).positions)
    # the radii are still draws from the law (the filter keeps independently of size)
    assert scipy.stats.kstest(a.radii, RADII.cdf).pvalue > 1e-3


@pytest.mark.parametrize("base, match", [
    (3, "base=3"), ({"volume_fraction": 0.5}, "'name'"), ("no-such-packer", "no-such-packer"),
])
def test_bad_base_is_a_parameter_error(base, match):
    with pytest.raises((ParameterError, ValueError), match=match):
        porosim.packer("grid-compact", volume_fraction=0.3, base=base)


def test_bad_base_option_names_the_option():
    with pytest.raises((ParameterError, ValueError, TypeError), match="volume_fraction"):
        porosim.packer("grid-compact", base={"name": "dense", "volume_fraction": 2.0})
