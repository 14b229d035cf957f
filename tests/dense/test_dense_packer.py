"""The ``dense`` packer through the registry: geometry, targets, jamming, errors, info."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import porosim
from porosim import units
from porosim.validate import as_points
from porosim.errors import PackingError, ParameterError

UM = units.um


# --- independent checks -----------------------------------------------------------------
def worst_overlap(p):
    """Largest pair overlap / radii sum, by cKDTree over the minimum image."""
    pos, rad = p.positions, p.radii
    if len(rad) < 2:
        return 0.0
    lo, hi = p.domain.bounds
    L = hi - lo
    per = np.array(p.domain.periodic)
    far = 10 * (L + 4 * rad.max())
    box = np.where(per, L, far)
    x = np.where(per, np.mod(pos - lo, L), pos - lo + far / 3)
    x = np.minimum(x, np.nextafter(box, 0))
    pairs = cKDTree(x, boxsize=box).query_pairs(2 * rad.max(), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[i] - x[j]
    d = np.where(per, d - L * np.round(d / L), d)
    s = rad[i] + rad[j]
    return float(max(0.0, np.max((s - np.sqrt(np.einsum("ij,ij->i", d, d))) / s)))


def assert_valid(p):
    assert np.all(p.domain.contains(p.positions, p.radii))
    assert worst_overlap(p) <= 1e-6
    assert p.info["max_overlap"] <= 1e-6


class Cylinder(porosim.Domain):
    """A cylinder along z, radius ``radius``, height ``height``, base centred at the origin."""

    name = "test-cylinder"

    def __init__(self, radius, height):
        self.radius, self.height = float(radius), float(height)

    @property
    def params(self):
        return {"radius": self.radius, "height": self.height}

    @property
    def volume(self):
        return np.pi * self.radius**2 * self.height

    @property
    def bounds(self):
        R = self.radius
        return np.array([-R, -R, 0.0]), np.array([R, R, self.height])

    @property
    def faces(self):
        return ("side", "bottom", "top")

    def _parts(self, points):
        p = as_points(points)
        return {"side": np.hypot(p[:, 0], p[:, 1]) - self.radius, "bottom": -p[:, 2],
                "top": p[:, 2] - self.height}

    def signed_distance(self, points):
        return np.max(np.stack(list(self._parts(points).values())), axis=0)

    def face_distance(self, face, points):
        self._check_face(face)
        return np.abs(self._parts(points)[face])


RADII = porosim.distribution("uniform", low=20 * UM, high=30 * UM)


def box(side_um, periodic=(False, False, False)):
    return porosim.domain("box", lengths=(side_um * UM,) * 3, periodic=periodic)


# --- registry and the design's calls ----------------------------------------------------
def test_registered_through_entry_point():
    assert "dense" in porosim.available("packers")
    packer = porosim.packer("dense", volume_fraction=0.6)
    assert type(packer).__name__ == "DensePacker" and packer.name == "dense"
    assert packer.get_params()["volume_fraction"] == 0.6
    assert porosim.packer("dense").volume_fraction is None


def test_design_example_with_walls_and_info():
    dom = box(400)               # walls at 8 diameters: such a bed jams near 0.58
    p = porosim.packer("dense", volume_fraction=0.55).pack(dom, RADII, seed=1)
    assert_valid(p)
    assert abs(p.volume_fraction - 0.55) <= 0.002
    info = p.info
    assert info["packer"] == "dense" and info["seed"] == 1 and info["target_reached"] is True
    assert info["volume_fraction_reached"] == pytest.approx(p.volume_fraction, rel=1e-12)
    assert len(info["energy_history"]) == len(info["fraction_history"]) == info["stages"] >= 1
    assert info["iterations"] > 0 and info["contact_tolerance"] > 0
    for key in ("dense_time", "wall_time"):
        assert info[key] >= 0
    assert p.contacts().number_of_nodes() == len(p)


# --- invariants -------------------------------------------------------------------------
@settings(max_examples=6)
@given(seed=st.integers(0, 2**31 - 1), phi=st.floats(0.05, 0.6),
       per=st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_invariants(seed, phi, per):
    dom = box(400, periodic=per)
    p = porosim.packer("dense", volume_fraction=phi).pack(dom, RADII, seed=seed)
    assert_valid(p)
    assert abs(p.volume_fraction - phi) <= 0.002
    assert p.radii.min() >= 20 * UM and p.radii.max() <= 30 * UM


def test_same_seed_same_bed_other_seed_other_bed():
    dom = box(300, periodic=(True, False, True))
    a = porosim.packer("dense", volume_fraction=0.55).pack(dom, RADII, seed=4)
    b = porosim.packer("dense", volume_fraction=0.55).pack(dom, RADII, seed=4)
    c = porosim.packer("dense", volume_fraction=0.55).pack(dom, RADII, seed=5)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.radii, b.radii)
    assert not (len(a) == len(c) and np.allclose(a.positions, c.positions))


def test_radii_follow_the_law_at_jamming():
    """Random removal keeps the radii draws of the law (KS at sampling noise)."""
    law = porosim.distribution(scipy.stats.lognorm(0.25, scale=25 * UM), low=10 * UM,
                               high=60 * UM)
    dom = box(500, periodic=(True, True, True))
    # a quench at the drawn fraction (no deeper) jams below it: spheres are removed at random
    for kw, removed in (({}, False), ({"quench_fraction": 0.6}, True)):
        p = porosim.packer("dense", **kw).pack(dom, law, seed=3)
        assert_valid(p)
        assert (p.info["removed"] > 0) == removed
        assert scipy.stats.kstest(p.radii, law.cdf).pvalue > 0.01


def test_unresolved_jamming_is_valid_and_stops_once_the_radii_fit():
    """resolve_jamming=False: a valid bed at the drawn radii, drawn a little looser, in
    fewer iterations; its jamming fraction is only a lower bound (>= the bed's fraction)."""
    dom = box(400, periodic=(True, True, True))
    a = porosim.packer("dense").pack(dom, RADII, seed=6)
    b = porosim.packer("dense", resolve_jamming=False).pack(dom, RADII, seed=6)
    c = porosim.packer("dense", resolve_jamming=False).pack(dom, RADII, seed=6)
    assert_valid(b)
    assert np.array_equal(b.positions, c.positions) and np.array_equal(b.radii, c.radii)
    assert a.info["jamming_resolved"] is True and b.info["jamming_resolved"] is False
    assert b.info["removed"] == 0
    assert 0.0 <= a.volume_fraction - b.volume_fraction < 0.003     # 595 spheres: 0.001 each
    assert b.volume_fraction <= b.info["jamming_fraction"] < a.info["jamming_fraction"]
    assert b.info["iterations"] < a.info["iterations"]
    assert scipy.stats.kstest(b.radii, RADII.cdf).pvalue > 0.01


# --- targets ----------------------------------------------------------------------------
@pytest.mark.parametrize("per", [(True, True, True), (False, False, False),
                                 (True, False, False)])
def test_target_met_within_tolerance(per):
    dom = box(360, periodic=per)
    for phi in (0.35, 0.62 if all(per) else 0.55):
        p = porosim.packer("dense", volume_fraction=phi).pack(dom, RADII, seed=2)
        assert_valid(p)
        assert abs(p.volume_fraction - phi) <= 0.002


def test_jamming_coordination_and_targets_at_and_beyond_it():
    dom = box(360, periodic=(True, True, True))
    p = porosim.packer("dense").pack(dom, RADII, seed=7)
    assert_valid(p)
    phi_j = p.volume_fraction
    assert 0.625 < phi_j < 0.66
    assert p.info["jamming_fraction"] >= phi_j
    assert p.info["jamming_fraction"] - phi_j < 0.008     # removal rounds overshoot a little
    # the force network: isostatic for the non-rattlers
    assert 5.7 < p.info["coordination"] < 6.4
    assert 0 <= p.info["rattlers"] < 0.15 * len(p)
    z = p.coordination_numbers()
    assert z.mean() > 5.0
    # a target just below the jamming fraction is met; far above it is not
    q = porosim.packer("dense", volume_fraction=phi_j - 0.01).pack(dom, RADII, seed=8)
    assert_valid(q)
    assert abs(q.volume_fraction - (phi_j - 0.01)) <= 0.002
    with pytest.raises(PackingError, match=r"jammed at 0\.6\d+"):
        porosim.packer("dense", volume_fraction=0.70).pack(dom, RADII, seed=8)
    r = porosim.packer("dense", volume_fraction=0.70, allow_partial=True).pack(dom, RADII, seed=8)
    assert_valid(r)
    assert r.info["target_reached"] is False and 0.62 < r.volume_fraction < 0.66


# --- hard cases -------------------------------------------------------------------------
def test_size_ratio_ten_to_one():
    law = porosim.distribution("uniform", low=5 * UM, high=50 * UM)
    dom = box(600, periodic=(False, True, False))
    p = porosim.packer("dense", volume_fraction=0.55).pack(dom, law, seed=1)
    assert_valid(p)
    assert abs(p.volume_fraction - 0.55) <= 0.002
    assert p.radii.max() / p.radii.min() > 5


def test_domain_barely_larger_than_one_sphere():
    law = porosim.distribution(scipy.stats.uniform(loc=20 * UM, scale=0.5 * UM))
    dom = box(41.5)
    p = porosim.packer("dense").pack(dom, law, seed=1)
    assert_valid(p)
    assert len(p) == 1
    with pytest.raises(PackingError, match="nearest count"):
        porosim.packer("dense", volume_fraction=0.3).pack(dom, law, seed=1)


def test_domain_smaller_than_one_sphere():
    with pytest.raises(ParameterError, match="smaller than one sphere"):
        porosim.packer("dense").pack(box(35), RADII, seed=1)
    with pytest.raises(ParameterError, match="smaller than one sphere"):
        porosim.packer("dense", volume_fraction=0.3).pack(Cylinder(15 * UM, 1e-3), RADII, seed=1)


def test_hemisphere_domain():
    L = 400 * UM
    dom = porosim.domain("hemisphere", lengths=(L, L, L), radii=(0.3 * L, 0.25 * L))
    p = porosim.packer("dense", volume_fraction=0.5).pack(dom, RADII, seed=3)
    assert_valid(p)
    assert abs(p.volume_fraction - 0.5) <= 0.002


def test_tutorial_annulus_domain(annulus_class):
    # the tutorials' annulus (tutorials/custom_domain.py): curved faces only, through
    # its signed distance
    dom = annulus_class(inner=100 * UM, outer=300 * UM, height=250 * UM)
    p = porosim.packer("dense", volume_fraction=0.5).pack(dom, RADII, seed=4)
    assert_valid(p)
    assert abs(p.volume_fraction - 0.5) <= 0.002


def test_cylinder_domain():
    dom = Cylinder(200 * UM, 300 * UM)
    q = porosim.packer("dense", volume_fraction=0.5).pack(dom, RADII, seed=2)
    assert_valid(q)
    assert abs(q.volume_fraction - 0.5) <= 0.002


def test_cylinder_domain_jammed():
    dom = Cylinder(120 * UM, 200 * UM)
    p = porosim.packer("dense").pack(dom, RADII, seed=2)
    assert_valid(p)
    assert 0.45 < p.volume_fraction < 0.66


def test_progress_bar(capsys):
    p = porosim.packer("dense", volume_fraction=0.3).pack(box(300), RADII, seed=1, progress=True)
    assert_valid(p)
    assert "dense volume fraction" in capsys.readouterr().err


# --- bad input --------------------------------------------------------------------------
@pytest.mark.parametrize("kw, name", [
    ({"volume_fraction": 0.0}, "volume_fraction"), ({"volume_fraction": 1.2}, "volume_fraction"),
    ({"volume_fraction": "dense"}, "volume_fraction"), ({"growth_step": 0}, "growth_step"),
    ({"growth_step": 0.5}, "growth_step"), ({"jamming_resolution": -1}, "jamming_resolution"),
    ({"max_stage_iterations": 5}, "max_stage_iterations"),
    ({"contact_tolerance": -1.0}, "contact_tolerance"), ({"allow_partial": 1}, "allow_partial"),
    ({"quench_fraction": 1.5}, "quench_fraction"),
    ({"resolve_jamming": "no"}, "resolve_jamming"),
])
def test_bad_parameters(kw, name):
    with pytest.raises(ParameterError, match=re.escape(name)):
        porosim.packer("dense", **kw)


def test_bad_domain_and_periodic_side():
    with pytest.raises(ParameterError, match="domain"):
        porosim.packer("dense").pack("box", RADII, seed=1)
    thin = porosim.domain("box", lengths=(400 * UM, 400 * UM, 90 * UM),
                          periodic=(False, False, True))
    with pytest.raises(ParameterError, match="periodic side z"):
        porosim.packer("dense", volume_fraction=0.3).pack(thin, RADII, seed=1)


# --- hard cases -------------------------------------------------------------------------
BIG_AND_SMALL = porosim.distribution("uniform", low=5 * UM, high=100 * UM)   # 20:1


@pytest.mark.parametrize("seed, partial", [(1, True), (5, False)])
def test_big_spheres_jammed_from_the_random_start(seed, partial):
    # 20:1 radii in a walled box four of the largest diameters wide: the random start at
    # the target jams at once (the decompressions, 8 % in volume, leave balanced overlaps);
    # that used to be a RuntimeError. Now a bed (partial) or the jamming fraction (error).
    dom = box(400)
    packer = porosim.packer("dense", volume_fraction=0.5, allow_partial=partial)
    if not partial:
        with pytest.raises(PackingError, match=r"could not reach volume_fraction=0\.5: the "
                                               r"bed jammed at 0\.4"):
            packer.pack(dom, BIG_AND_SMALL, seed=seed)
        return
    p = packer.pack(dom, BIG_AND_SMALL, seed=seed)
    assert_valid(p)
    assert p.info["target_reached"] is False
    assert 0.3 < p.volume_fraction < 0.5


@pytest.mark.parametrize("low_um, side_um", [(10, 600), (5, 600)])
def test_size_ratios_10_and_20_to_1_jam_periodic(low_um, side_um):
    law = porosim.distribution("uniform", low=low_um * UM, high=100 * UM)
    p = porosim.packer("dense").pack(box(side_um, (True,) * 3), law, seed=1)
    assert_valid(p)
    assert 0.60 < p.volume_fraction < 0.68
    assert p.radii.max() / p.radii.min() > 0.6 * 100 / low_um


@pytest.mark.parametrize("periodic", [(True, True, False), (False, False, False)])
@pytest.mark.parametrize("thickness", [1.001, 1.05])
def test_slab_about_one_diameter_thick(periodic, thickness):
    # one layer of spheres: every centre within (thickness - 1) r of the mid-plane
    r = 20 * UM
    dom = porosim.domain("box", lengths=(300 * UM, 300 * UM, thickness * 2 * r), periodic=periodic)
    p = porosim.packer("dense").pack(dom, porosim.distribution("constant", radius=r), seed=1)
    assert_valid(p)
    assert len(p) > 30
    # exactly one diameter: the law cannot be placed but at one plane, refused
    exact = porosim.domain("box", lengths=(300 * UM, 300 * UM, 2 * r), periodic=periodic)
    with pytest.raises(ParameterError, match="smaller than one sphere"):
        porosim.packer("dense").pack(exact, porosim.distribution("constant", radius=r), seed=1)


@pytest.mark.parametrize("q", [1e-9, 0.3, 0.999999])
def test_quench_fraction_near_its_bounds(q):
    # below the drawn fraction the quench is at the drawn radii; near 1 it is deep
    p = porosim.packer("dense", quench_fraction=q).pack(box(200, (True,) * 3),
                                                       porosim.distribution("constant", radius=20 * UM),
                                                       seed=1)
    assert_valid(p)
    assert 0.6 < p.volume_fraction < 0.66


@pytest.mark.parametrize("q", [0.0, 1.0, -1, float("nan"), "a", None, True])
def test_quench_fraction_junk(q):
    with pytest.raises(ParameterError, match="quench_fraction"):
        porosim.packer("dense", quench_fraction=q)


@pytest.mark.parametrize("partial", [False, True])
def test_targets_at_and_beyond_jamming(partial):
    dom, law = box(200, (True,) * 3), porosim.distribution("constant", radius=20 * UM)
    for target in (0.64, 0.70):
        packer = porosim.packer("dense", volume_fraction=target, allow_partial=partial)
        if not partial:
            with pytest.raises(PackingError, match="could not reach"):
                packer.pack(dom, law, seed=1)
            continue
        p = packer.pack(dom, law, seed=1)
        assert_valid(p)
        assert p.info["target_reached"] is False and p.volume_fraction < target


@pytest.mark.parametrize("side_um, n", [(100.01, 1), (100, 2)])
def test_domains_for_one_or_two_spheres(side_um, n):
    # a walled cube barely larger than one sphere holds one; N = 2 in a 1 x 1 x 2 box
    r = 50 * UM if n == 1 else 24.9 * UM
    lengths = (side_um * UM,) * 3 if n == 1 else (50 * UM, 50 * UM, 100 * UM)
    dom = porosim.domain("box", lengths=lengths, periodic=False)
    p = porosim.packer("dense").pack(dom, porosim.distribution("constant", radius=r), seed=1)
    assert_valid(p)
    assert len(p) == n


def test_the_last_removal_round_is_checked():
    # a 3-diameter box: one sphere removed per round; the 8th re-jam reaches the drawn
    # radii (jamming scale 1.000007) and is a bed, not "did not settle"
    dom = porosim.domain("box", lengths=np.array([68.0821523, 60.0, 92.09269755]) * UM,
                         periodic=(False, True, True))
    p = porosim.packer("dense").pack(dom, porosim.distribution("constant", radius=10 * UM),
                                     seed=125)
    assert_valid(p)
    assert p.info["removed"] == 8 and p.info["jamming_scale"] >= 1.0


def test_a_bed_that_jams_whatever_the_density_is_refused_clearly():
    dom = porosim.domain("box", lengths=np.array([60.0, 61.50232969, 60.0]) * UM,
                         periodic=(True, False, True))
    with pytest.raises(PackingError, match=r"still jams at 0\.99\d+ of the drawn radii after "
                                           r"removing 8 of 34 spheres.*shortest side is 3 largest"):
        porosim.packer("dense").pack(dom, porosim.distribution("constant", radius=10 * UM),
                                     seed=103)
