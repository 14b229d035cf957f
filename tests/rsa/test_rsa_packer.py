"""The ``rsa`` packer through the registry: geometry, reproducibility, errors, info."""

from __future__ import annotations

import re
import time
from typing import Any

import numpy as np
import pytest
import scipy.stats
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist, squareform

import porosim
from porosim import units
from porosim.errors import PackingError, ParameterError


# --- independent checks -----------------------------------------------------------------
def assert_no_overlap(p, rel=1e-12):
    """No two spheres interpenetrate (minimum image on periodic axes), via cKDTree."""
    pos, rad = p.positions, p.radii
    if len(rad) < 2:
        return
    lo, hi = p.domain.bounds
    L = hi - lo
    per = np.array(p.domain.periodic)
    x = pos - lo
    far = 10 * (L + 4 * rad.max())                  # no wrap on wall axes
    box = np.where(per, L, far)
    x = np.where(per, np.mod(x, L), x + far / 3)
    x = np.minimum(x, np.nextafter(box, 0))
    tree = cKDTree(x, boxsize=box)
    pairs = tree.query_pairs(2 * rad.max(), output_type="ndarray")
    if len(pairs) == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[i] - x[j]
    d = np.where(per, d - L * np.round(d / L), d)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    s = rad[i] + rad[j]
    bad = dist < s * (1 - rel)
    assert not bad.any(), f"{bad.sum()} overlapping pairs, worst depth {np.max(s - dist):.3g} m"


def assert_inside(p):
    lo, hi = p.domain.bounds
    pos, rad = p.positions, p.radii
    for a, wraps in enumerate(p.domain.periodic):
        if wraps:
            assert np.all((pos[:, a] >= lo[a]) & (pos[:, a] < hi[a]))
        else:
            assert np.all(pos[:, a] - rad >= lo[a]) and np.all(pos[:, a] + rad <= hi[a])
    assert np.all(p.domain.contains(pos, rad))


# --- registry ---------------------------------------------------------------------------
def test_registered_through_entry_point():
    assert "rsa" in porosim.available("packers")
    packer = porosim.packer("rsa", volume_fraction=0.1)
    assert type(packer).__name__ == "RSAPacker" and packer.name == "rsa"
    assert packer.get_params()["volume_fraction"] == 0.1


def test_design_example_and_info():
    """The call of DESIGN.md, exactly."""
    box = porosim.domain("box", lengths=(1 * units.mm,) * 3)
    radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    p = porosim.packer("rsa", volume_fraction=0.2).pack(box, radii, seed=1)
    assert p.volume_fraction >= 0.2
    info = p.info
    assert info["packer"] == "rsa" and info["seed"] == 1
    assert info["target_reached"] is True and info["stop_reason"] == "target"
    assert info["volume_fraction_reached"] == pytest.approx(p.volume_fraction, rel=1e-12)
    assert info["attempts"] >= len(p) and 0 < info["acceptance"] <= 1
    assert info["contact_tolerance"] == pytest.approx(1e-9 * 2 * p.radii.mean())
    for key in ("kernel_time", "rsa_time", "wall_time", "rate"):
        assert info[key] >= 0
    assert_no_overlap(p)
    assert_inside(p)
    # the contact graph: one node per sphere, an edge exactly where the gap <= tolerance
    g = p.contacts()
    assert g.number_of_nodes() == len(p)
    gap = squareform(pdist(p.positions)) - p.radii[:, None] - p.radii[None, :]
    i, j = np.nonzero(np.triu(gap <= info["contact_tolerance"], 1))
    assert {tuple(e) for e in map(sorted, g.edges())} == set(zip(i.tolist(), j.tolist()))


# --- geometry for any seed and radius law -----------------------------------------------
@st.composite
def scenarios(draw):
    kind = draw(st.sampled_from(["uniform", "lognormal", "constant", "weibull"]))
    a = 1.0 * units.um
    if kind == "uniform":
        ratio = draw(st.floats(1.05, 10.0))
        law = porosim.distribution("uniform", low=a, high=ratio * a)
        scale = ratio * a
    elif kind == "lognormal":
        cv = draw(st.floats(0.05, 0.6))
        ratio = draw(st.floats(2.0, 10.0))
        law = porosim.distribution("lognormal", mean=2 * a, std=cv * 2 * a,
                                   low=2 * a / ratio ** 0.5, high=2 * a * ratio ** 0.5)
        scale = 2 * a * ratio ** 0.5
    elif kind == "constant":
        law = porosim.distribution(scipy.stats.uniform(loc=a, scale=1e-3 * a))
        scale = a
    else:
        law = porosim.distribution(scipy.stats.weibull_min(3.55, scale=1.5 * a))  # unbounded
        scale = 3 * a
    n_side = draw(st.floats(4.0, 14.0))
    aspect = draw(st.lists(st.floats(0.5, 2.0), min_size=3, max_size=3))
    lengths = tuple(n_side * scale * f for f in aspect)
    origin = tuple(draw(st.lists(st.floats(-1e-3, 1e-3), min_size=3, max_size=3)))
    periodic = tuple(draw(st.lists(st.booleans(), min_size=3, max_size=3)))
    box = porosim.domain("box", lengths=lengths, origin=origin, periodic=periodic)
    phi = draw(st.floats(0.02, 0.3))
    seed = draw(st.integers(0, 2**31 - 1))
    redraw = draw(st.booleans())
    return box, law, phi, seed, redraw


@given(scenarios())
def test_never_overlaps_and_stays_inside(case):
    box, law, phi, seed, redraw = case
    packer = porosim.packer("rsa", volume_fraction=phi, max_failures=500,
                            allow_partial=True, redraw_radius=redraw, max_spheres=3000)
    p = packer.pack(box, law, seed=seed)
    assert_no_overlap(p)
    assert_inside(p)
    lo_r, hi_r = law.support
    assert np.all((p.radii >= lo_r) & (p.radii <= hi_r))
    assert p.info["volume_fraction_reached"] == pytest.approx(p.volume_fraction, rel=1e-9, abs=1e-15)
    if p.info["target_reached"]:
        assert p.volume_fraction >= phi
    assert len(p.overlaps()[0]) == 0


def test_periodic_spheres_cross_the_faces():
    L = 60 * units.um
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    p = porosim.packer("rsa", volume_fraction=0.3).pack(cell, porosim.FixedRadius(4 * units.um), seed=4)
    lo, hi = cell.bounds
    crossing = np.any((p.positions - p.radii[:, None] < lo) | (p.positions + p.radii[:, None] > hi), axis=1)
    assert crossing.any()                  # wrapping is exercised, not avoided
    assert_no_overlap(p)
    assert p.volume_fraction >= 0.3


def test_wide_size_ratio_small_spheres_fill_between_large():
    box = porosim.domain("box", lengths=(200 * units.um,) * 3)
    law = porosim.distribution("uniform", low=2 * units.um, high=20 * units.um)
    p = porosim.packer("rsa", volume_fraction=0.25, redraw_radius=True).pack(box, law, seed=2)
    assert p.info["index_levels"] >= 3
    assert_no_overlap(p)
    assert_inside(p)


# --- reproducibility --------------------------------------------------------------------
def test_same_seed_same_packing_different_seed_differs():
    box = porosim.domain("box", lengths=(150 * units.um,) * 3, periodic=(True, False, False))
    law = porosim.distribution("lognormal", mean=6 * units.um, std=2 * units.um)
    packer = porosim.packer("rsa", volume_fraction=0.2, redraw_radius=True)
    a, b = packer.pack(box, law, seed=7), packer.pack(box, law, seed=7)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    c = packer.pack(box, law, seed=8)
    assert len(c) != len(a) or not np.array_equal(c.positions, a.positions)
    g = packer.pack(box, law, seed=np.random.default_rng(7))
    np.testing.assert_array_equal(g.positions, a.positions)


def test_radii_follow_the_law_without_redraw():
    """Classic take-and-place keeps each drawn radius: the radii are a sample of the law."""
    box = porosim.domain("box", lengths=(400 * units.um,) * 3)
    law = porosim.distribution("uniform", low=5 * units.um, high=15 * units.um)
    p = porosim.packer("rsa", volume_fraction=0.15).pack(box, law, seed=3)
    assert len(p) > 500
    assert scipy.stats.kstest(p.radii, law.cdf).pvalue > 1e-3


# --- honest failure ---------------------------------------------------------------------
def test_unreachable_target_raises_fast_with_what_was_reached():
    box = porosim.domain("box", lengths=(100 * units.um,) * 3)
    packer = porosim.packer("rsa", volume_fraction=0.5, max_failures=3000)
    start = time.perf_counter()
    with pytest.raises(PackingError) as err:
        packer.pack(box, porosim.FixedRadius(5 * units.um), seed=0)
    assert time.perf_counter() - start < 20
    msg = str(err.value)
    assert "volume_fraction=0.5" in msg and "spheres" in msg
    reached = float(re.search(r"reached ([0-9.]+) with ([0-9]+) spheres", msg).group(1))
    assert 0.2 < reached < 0.39
    assert "0.384" in msg and "allow_partial" in msg


def test_allow_partial_returns_what_was_reached():
    box = porosim.domain("box", lengths=(100 * units.um,) * 3)
    p = porosim.packer("rsa", volume_fraction=0.5, max_failures=2000, allow_partial=True).pack(
        box, porosim.FixedRadius(5 * units.um), seed=0)
    assert p.info["target_reached"] is False and p.info["stop_reason"] == "max_failures"
    assert 0.25 < p.info["volume_fraction_reached"] < 0.39
    assert p.info["consecutive_failures"] == 2000
    assert_no_overlap(p)


def test_sphere_larger_than_box_fails_cleanly():
    box = porosim.domain("box", lengths=(10 * units.um,) * 3)
    with pytest.raises(PackingError, match="reached 0.0000 with 0 spheres"):
        porosim.packer("rsa", volume_fraction=0.1, max_failures=100).pack(
            box, porosim.FixedRadius(6 * units.um), seed=0)
    p = porosim.packer("rsa", volume_fraction=0.1, max_failures=100, allow_partial=True).pack(
        box, porosim.FixedRadius(6 * units.um), seed=0)
    assert len(p) == 0 and p.info["attempts"] == 100


def test_max_spheres_stops_without_error():
    box = porosim.domain("box", lengths=(100 * units.um,) * 3)
    p = porosim.packer("rsa", volume_fraction=0.3, max_spheres=25).pack(
        box, porosim.FixedRadius(5 * units.um), seed=1)
    assert len(p) == 25 and p.info["stop_reason"] == "max_spheres"
    assert p.info["target_reached"] is False


@pytest.mark.parametrize("params, name", [
    ({"volume_fraction": 0.0}, "volume_fraction"),
    ({"volume_fraction": 1.0}, "volume_fraction"),
    ({"volume_fraction": -0.2}, "volume_fraction"),
    ({"volume_fraction": float("nan")}, "volume_fraction"),
    ({"volume_fraction": "dense"}, "volume_fraction"),
    ({"max_failures": 0}, "max_failures"),
    ({"max_failures": 2.5}, "max_failures"),
    ({"max_spheres": 0}, "max_spheres"),
    ({"contact_tolerance": -1e-9}, "contact_tolerance"),
    ({"contact_tolerance": float("inf")}, "contact_tolerance"),
    ({"allow_partial": "yes"}, "allow_partial"),
    ({"redraw_radius": 1}, "redraw_radius"),
])
def test_bad_parameters_name_the_parameter(params: dict[str, Any], name: str):
    with pytest.raises(ParameterError, match=name):
        porosim.packer("rsa", **params)


def test_contact_tolerance_is_stored_and_used():
    box = porosim.domain("box", lengths=(100 * units.um,) * 3)
    p = porosim.packer("rsa", volume_fraction=0.2, contact_tolerance=2 * units.um).pack(
        box, porosim.FixedRadius(5 * units.um), seed=0)
    assert p.info["contact_tolerance"] == 2 * units.um
    i, j, gap = p.contact_pairs()
    assert len(i) > 0 and np.all(gap <= 2 * units.um) and np.all(gap >= -1e-15)


# --- a curved domain (not a Box): domain.contains decides ---------------------------------
class Ball(porosim.Domain):
    name = "test-ball"

    def __init__(self, radius: float) -> None:
        self.radius = float(radius)

    params = property(lambda self: {"radius": self.radius})
    volume = property(lambda self: 4.0 / 3.0 * np.pi * self.radius**3)
    bounds = property(lambda self: (np.full(3, -self.radius), np.full(3, self.radius)))
    faces = property(lambda self: ("surface",))

    def signed_distance(self, points):
        return np.linalg.norm(np.asarray(points, float).reshape(-1, 3), axis=1) - self.radius

    def face_distance(self, face, points):
        return np.abs(self.signed_distance(points))


class AskingBall(Ball):
    """The same ball with its own ``contains``: the packer must ask it per candidate."""

    calls = 0

    def contains(self, centres, radii):
        AskingBall.calls += 1
        return super().contains(centres, radii)


def test_non_box_domain_signed_distance_and_own_contains_agree():
    law = porosim.distribution("uniform", low=3 * units.um, high=6 * units.um)
    packer = porosim.packer("rsa", volume_fraction=0.2)
    ball = Ball(60 * units.um)
    p = packer.pack(ball, law, seed=9)
    assert np.all(np.linalg.norm(p.positions, axis=1) + p.radii <= ball.radius)
    assert p.volume_fraction >= 0.2 and p.info["domain_checks"] == 0   # in-kernel test
    assert_no_overlap(p)
    assert_inside(p)
    AskingBall.calls = 0
    q = packer.pack(AskingBall(60 * units.um), law, seed=9)            # asked per candidate
    assert q.info["domain_checks"] >= len(q) and AskingBall.calls >= len(q)
    np.testing.assert_array_equal(p.positions, q.positions)
    np.testing.assert_array_equal(p.radii, q.radii)
    assert p.info["attempts"] == q.info["attempts"]


class HalfBall(Ball):
    """A ball cut in half by its own ``contains`` (x >= r): signed distance is not enough."""

    volume = property(lambda self: 2.0 / 3.0 * np.pi * self.radius**3)

    def contains(self, centres, radii):
        centres = np.asarray(centres, float).reshape(-1, 3)
        return super().contains(centres, radii) & (centres[:, 0] >= np.asarray(radii))


def test_own_contains_decides():
    p = porosim.packer("rsa", volume_fraction=0.15).pack(
        HalfBall(50 * units.um), porosim.FixedRadius(4 * units.um), seed=2)
    assert np.all(p.positions[:, 0] >= p.radii) and p.volume_fraction >= 0.15
    assert_no_overlap(p)


def test_progress_bar(capsys):
    box = porosim.domain("box", lengths=(80 * units.um,) * 3)
    porosim.packer("rsa", volume_fraction=0.1).pack(box, porosim.FixedRadius(4 * units.um),
                                                   seed=0, progress=True)
    assert "rsa" in capsys.readouterr().err


def test_packing_round_trips_through_netcdf(tmp_path):
    cell = porosim.domain("box", lengths=(80 * units.um,) * 3, periodic=(True, True, False))
    p = porosim.packer("rsa", volume_fraction=0.2).pack(cell, porosim.FixedRadius(4 * units.um), seed=5)
    p.write(tmp_path / "bed.nc")
    q = porosim.Packing.read(tmp_path / "bed.nc")
    np.testing.assert_array_equal(q.positions, p.positions)
    np.testing.assert_array_equal(q.radii, p.radii)
    for key in ("volume_fraction_reached", "target_reached", "stop_reason", "attempts",
                "contact_tolerance"):
        assert q.info[key] == p.info[key]


@pytest.mark.parametrize("side_um, periodic", [(120, False), (180, False), (300, True), (600, False)])
def test_default_fills_any_box_without_error(side_um, periodic):
    """The default (volume_fraction=None) saturates: it works in boxes a few diameters wide
    with walls, where any fixed fraction such as the former 0.3 fails."""
    box = porosim.domain("box", lengths=(side_um * 1e-6,) * 3, periodic=(periodic,) * 3)
    radii = porosim.distribution("uniform", low=20e-6, high=40e-6)
    p = porosim.packer("rsa").pack(box, radii, seed=3)
    assert len(p) > 0 and p.info["target_reached"] and p.info["stop_reason"] == "max_failures"
    assert p.info["volume_fraction_target"] is None
    assert 0.0 < p.volume_fraction < 0.45
    assert len(p.overlaps()[0]) == 0 and bool(np.all(box.contains(p.positions, p.radii)))
    with pytest.raises(porosim.errors.PackingError):   # what the old default did here
        porosim.packer("rsa", volume_fraction=0.3).pack(
            porosim.domain("box", lengths=(120e-6,) * 3), radii, seed=3)
