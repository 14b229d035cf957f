"""grid-compact through the registry: guarantees, targets, errors, info."""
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


def _independent_no_overlap(p):
    """No two spheres overlap, by scipy's cKDTree (minimum image on periodic axes)."""
    if len(p) < 2:
        return True
    lo, hi = p.domain.bounds
    per = np.asarray(p.domain.periodic)
    pos = p.positions - lo
    if per.any():
        L = np.where(per, hi - lo, 1e9 * (hi - lo).max())
        pos = np.where(per, np.mod(pos, hi - lo), pos)
        tree = cKDTree(pos, boxsize=L)
    else:
        L = None
        tree = cKDTree(pos)
    i, j = tree.query_pairs(2 * p.radii.max(), output_type="ndarray").T
    d = pos[i] - pos[j]
    if L is not None:
        d -= np.where(per, (hi - lo) * np.round(d / np.where(per, hi - lo, 1)), 0)
    return bool(np.all(np.linalg.norm(d, axis=1) >= p.radii[i] + p.radii[j]))


def test_found_through_the_entry_point():
    assert "grid-compact" in porosim.available("packers")
    packer = porosim.packer("grid-compact", volume_fraction=0.2)
    assert type(packer).__name__ == "GridCompactPacker"
    assert packer.get_params()["volume_fraction"] == 0.2


@pytest.mark.parametrize("kw, name", [
    (dict(volume_fraction=1.2), "volume_fraction"), (dict(volume_fraction=0), "volume_fraction"),
    (dict(rho=0), "rho"), (dict(rho=-1), "rho"), (dict(n_neighbor=-1), "n_neighbor"),
    (dict(n_neighbor=1.5), "n_neighbor"), (dict(overfill=1.0), "overfill"),
    (dict(init_noise=-0.1), "init_noise"), (dict(max_iterations=0), "max_iterations"),
    (dict(density=3), "density"), (dict(debias_radii="yes"), "debias_radii"),
])
def test_bad_parameters_name_themselves(kw, name):
    with pytest.raises(ParameterError, match=name):
        porosim.packer("grid-compact", **kw)


@settings(max_examples=40)
@given(seed=st.integers(0, 2**31), low=st.floats(0.02, 0.1),
       ratio=st.sampled_from([1.0, 1.2, 2.0, 5.0, 10.0]), box=st.floats(0.15, 2.0),
       aspect=st.sampled_from([(1, 1, 1), (1, 0.3, 2), (3, 1, 0.5)]),
       noise=st.sampled_from([0.0, 0.1, 1.0]), n_nb=st.integers(0, 2),
       periodic=st.sampled_from([(False,) * 3, (True,) * 3, (True, False, True)]),
       frac=st.sampled_from([None, 0.05, 0.15]),
       origin=st.sampled_from([(0, 0, 0), (1.5, -2.0, 0.25), (-100.0, 3.0, 7.0)]),
       lognormal=st.booleans())
def test_never_an_overlap_and_always_inside(seed, low, ratio, box, aspect, noise, n_nb,
                                            periodic, frac, origin, lognormal):
    lengths = tuple(box * a * mm for a in aspect)
    dom = porosim.domain("box", lengths=lengths, periodic=periodic,
                         origin=tuple(o * mm for o in origin))
    if lognormal:   # a long tail: coefficient of variation (ratio - 1) / 2
        radii = porosim.distribution("lognormal", mean=low * mm,
                                     std=max(0.1, (ratio - 1) / 2) * low * mm)
    elif ratio == 1.0:
        radii = porosim.distribution("constant", radius=low * mm)
    else:
        radii = porosim.distribution("uniform", low=low * mm, high=low * ratio * mm)
    packer = porosim.packer("grid-compact", volume_fraction=frac, init_noise=noise,
                            n_neighbor=n_nb)
    try:
        p = packer.pack(dom, radii, seed=seed)
    except PackingError as exc:             # tiny boxes may not reach the target: say so
        assert "largest achievable" in str(exc)
        return
    assert _independent_no_overlap(p)
    assert np.all(dom.contains(p.positions, p.radii))
    i, j, depth = p.overlaps()
    assert len(i) == 0


def test_weibull_law_and_tiny_domain():
    weibull = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7 * units.um))
    box = porosim.domain("box", lengths=(0.1 * mm,) * 3)
    p = porosim.packer("grid-compact").pack(box, weibull, seed=2)
    assert 1 <= len(p) < 200 and _independent_no_overlap(p)
    assert np.all(box.contains(p.positions, p.radii))


@pytest.mark.parametrize("target", [0.05, 0.2, 0.28])
def test_volume_fraction_within_two_percent(target):
    box = porosim.domain("box", lengths=(1.5 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    p = porosim.packer("grid-compact", volume_fraction=target).pack(box, radii, seed=7)
    assert len(p) >= 1000
    assert abs(p.volume_fraction - target) / target < 0.02


def test_info_reports_compact_fraction_and_stage_times():
    box = porosim.domain("box", lengths=(1 * mm,) * 3)
    radii = porosim.distribution("uniform", low=30 * units.um, high=50 * units.um)
    p = porosim.packer("grid-compact", volume_fraction=0.1).pack(box, radii, seed=0)
    info = p.info
    assert info["packer"] == "grid-compact" and info["seed"] == 0
    assert 0.25 < info["compact_fraction"] < 0.5
    assert info["compact_count"] > len(p)
    assert info["max_volume_fraction"] > 0.1
    assert set(info["stage_times"]) == {"generate", "place", "compact", "prune", "filter"}
    assert all(t >= 0 for t in info["stage_times"].values())
    assert info["contact_tolerance"] == pytest.approx(0.05 * 40 * units.um)
    bed = porosim.packer("grid-compact").pack(box, radii, seed=0)
    assert bed.volume_fraction == pytest.approx(bed.info["compact_fraction"])


def test_progress_bar_does_not_change_the_result(capsys):
    box = porosim.domain("box", lengths=(0.4 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    pk = porosim.packer("grid-compact", volume_fraction=0.2)
    a = pk.pack(box, radii, seed=1, progress=True)
    assert "grid-compact" in capsys.readouterr().err
    np.testing.assert_array_equal(a.positions, pk.pack(box, radii, seed=1).positions)


def test_same_seed_same_packing():
    box = porosim.domain("box", lengths=(0.6 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    pk = porosim.packer("grid-compact", volume_fraction=0.2)
    a, b = pk.pack(box, radii, seed=4), pk.pack(box, radii, seed=4)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions[:10], pk.pack(box, radii, seed=5).positions[:10])


def test_target_above_the_compact_bed_says_the_largest_achievable():
    box = porosim.domain("box", lengths=(0.6 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    with pytest.raises(PackingError, match="largest achievable volume_fraction = 0\\.[23]"):
        porosim.packer("grid-compact", volume_fraction=0.5).pack(box, radii, seed=0)


def test_density_peak_above_the_bed_says_the_largest_achievable():
    box = porosim.domain("box", lengths=(2 * mm, 1 * mm, 1 * mm))
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    d = porosim.density("normal", axis="x", mean=1 * mm, std=0.1 * mm)
    with pytest.raises(PackingError) as exc:
        porosim.packer("grid-compact", volume_fraction=0.1, density=d).pack(box, radii, seed=0)
    msg = str(exc.value)
    assert "largest achievable volume_fraction" in msg and "> 1" in msg
    best = float(re.search(r"largest achievable volume_fraction = ([0-9.]+(?:e-?[0-9]+)?)",
                           msg).group(1))
    p = porosim.packer("grid-compact", volume_fraction=0.95 * best, density=d).pack(box, radii, seed=0)
    assert p.volume_fraction == pytest.approx(0.95 * best, rel=0.02)


def test_iteration_cap_is_an_error_not_a_silent_quit():
    box = porosim.domain("box", lengths=(0.5 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    with pytest.raises(PackingError, match="max_iterations=2"):
        porosim.packer("grid-compact", max_iterations=2, rho=1e-4).pack(box, radii, seed=0)


def test_explicit_overfill_too_small_is_an_error():
    box = porosim.domain("box", lengths=(1 * mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    with pytest.raises(PackingError, match="overfill=1.01 is too small"):
        porosim.packer("grid-compact", overfill=1.01, n_neighbor=2).pack(box, radii, seed=0)


def test_density_without_volume_fraction_is_refused():
    d = porosim.density("normal", axis="x", mean=0.15 * mm, std=0.05 * mm)
    with pytest.raises(ParameterError, match="volume_fraction"):
        porosim.packer("grid-compact", density=d)


def test_contract_call_from_design():
    box = porosim.domain("box", lengths=(1 * units.mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    p = porosim.packer("grid-compact", volume_fraction=0.1,
                       density=porosim.density("normal", axis="x", mean=0.5 * units.mm,
                                               std=0.25 * units.mm)).pack(box, radii, seed=0)
    assert len(p) > 100 and _independent_no_overlap(p)
    g = p.contacts()
    assert g.number_of_nodes() == len(p)


class Ball(porosim.Domain):
    """A sphere of radius R centred at c: a curved domain for the pruning path."""

    name = "test-ball"

    def __init__(self, centre, radius):
        self.c, self.R = np.asarray(centre, float), float(radius)

    params = property(lambda self: {"centre": list(self.c), "radius": self.R})
    volume = property(lambda self: 4 / 3 * np.pi * self.R**3)
    bounds = property(lambda self: (self.c - self.R, self.c + self.R))
    faces = property(lambda self: ("surface",))

    def signed_distance(self, points):
        return np.linalg.norm(np.asarray(points, float) - self.c, axis=1) - self.R

    def face_distance(self, face, points):
        return np.abs(self.signed_distance(points))


def test_curved_domain_prunes_to_the_domain_and_hits_the_target():
    ball = Ball((1 * mm, 1 * mm, 1 * mm), 1 * mm)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    p = porosim.packer("grid-compact", volume_fraction=0.2).pack(ball, radii, seed=3)
    assert np.all(ball.contains(p.positions, p.radii)) and _independent_no_overlap(p)
    assert abs(p.volume_fraction - 0.2) / 0.2 < 0.02
    assert p.info["pruned_count"] > 0


def test_normal_radius_law_truncated():
    box = porosim.domain("box", lengths=(1 * mm,) * 3)
    radii = porosim.distribution("normal", mean=30 * units.um, std=8 * units.um,
                                 low=10 * units.um, high=60 * units.um)
    p = porosim.packer("grid-compact", volume_fraction=0.15).pack(box, radii, seed=1)
    assert p.radii.min() >= 10 * units.um and p.radii.max() <= 60 * units.um
    assert abs(p.volume_fraction - 0.15) / 0.15 < 0.02 and _independent_no_overlap(p)


def test_docstring_example_runs():
    import doctest
    import porosim_grid_compact.packer as mod
    result = doctest.testmod(mod)
    assert result.attempted > 0 and result.failed == 0


def test_regression_short_periodic_side_other_image_along_the_backoff():
    """Found by a random sweep: a periodic side shorter than two diameters; the sphere's
    back-off segment passed nearer to another image than the one nearest its end."""
    dom = porosim.domain("box", lengths=(0.0006768845976050072, 0.00042435771559346376,
                                         0.0008560007657858035),
                         origin=(-0.004232556959424524, -9.771485743900944e-05,
                                 0.004394881155284911), periodic=(False, True, False))
    low = 0.02326075684802525 * mm
    radii = porosim.distribution("uniform", low=low, high=10 * low)
    p = porosim.packer("grid-compact", init_noise=1.0, n_neighbor=0, rho=0.001).pack(
        dom, radii, seed=100533877)
    assert _independent_no_overlap(p)
