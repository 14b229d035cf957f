"""The RSA kernels against slow, obviously-correct NumPy twins.

* ``_overlaps`` (hierarchical cell lists, periodic wrap) against all pairs over all
  periodic images;
* the whole attempt loop (``run_rsa``) against a pure-Python take-and-place that draws
  the same random numbers in the same order and checks every placed sphere: the two must
  give the same packing bit for bit.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from porosim_rsa import _driver as D
from porosim_rsa import _kernels as K


# --- twins ------------------------------------------------------------------------------
def overlaps_twin(c, r, pos, rad, L, per):
    """Does a sphere (c, r) overlap any of (pos, rad)? All pairs, all periodic images."""
    if len(rad) == 0:
        return False
    shifts = [(-1, 0, 1) if p else (0,) for p in per]
    for s in itertools.product(*shifts):
        d = c - (pos + np.asarray(s) * L)
        if np.any(np.einsum("ij,ij->i", d, d) < (r + rad) ** 2):
            return True
    return False


def rsa_twin(lo, L, per, sample_radii, rng, target_volume, max_failures, redraw=False,
             max_spheres=None):
    """Take-and-place in plain Python, with the driver's order of random draws."""
    lo, L = np.asarray(lo, float), np.asarray(L, float)
    hi = lo + L
    pad = 4.0 * np.spacing(np.maximum(np.abs(lo), np.abs(hi)))
    radii_q = list(sample_radii(D.RADIUS_CHUNK))
    u = rng.random((D.UNIFORM_CHUNK, 3))
    ui = 0
    pos, rad = np.zeros((0, 3)), np.zeros(0)
    volume, fails, attempts = 0.0, 0, 0
    while True:
        if volume >= target_volume:
            return pos, rad, "target", attempts
        if max_spheres is not None and len(rad) >= max_spheres:
            return pos, rad, "max_spheres", attempts
        if fails >= max_failures:
            return pos, rad, "max_failures", attempts
        if not radii_q:
            radii_q = list(sample_radii(D.RADIUS_CHUNK))
        if ui >= len(u):
            u, ui = rng.random((D.UNIFORM_CHUNK, 3)), 0
        r = radii_q[0]
        t, ui, attempts = u[ui], ui + 1, attempts + 1
        c = np.empty(3)
        fits = True
        for a in range(3):
            if per[a]:
                c[a] = lo[a] + t[a] * L[a]
                if c[a] >= hi[a]:
                    c[a] = lo[a]
                fits &= 2 * r <= L[a]
            else:
                m0, m1 = lo[a] + r + pad[a], lo[a] + L[a] - r - pad[a]
                if m1 < m0:
                    fits = False
                    c[a] = lo[a]
                else:
                    c[a] = min(m0 + t[a] * (m1 - m0), m1)
        if fits and not overlaps_twin(c, r, pos, rad, L, per):
            pos, rad = np.vstack([pos, c]), np.append(rad, r)
            volume += 4.0 / 3.0 * math.pi * r**3
            fails = 0
            radii_q.pop(0)
        else:
            fails += 1
            if redraw:
                radii_q.pop(0)


# --- _overlaps --------------------------------------------------------------------------
@st.composite
def stored_spheres(draw):
    per = tuple(draw(st.lists(st.booleans(), min_size=3, max_size=3)))
    L = np.array(draw(st.lists(st.floats(0.5, 3.0), min_size=3, max_size=3)))
    ratio = draw(st.floats(1.0, 10.0))
    r_max = draw(st.floats(0.02, 0.25))
    n = draw(st.integers(0, 60))
    seed = draw(st.integers(0, 2**32 - 1))
    return per, L, ratio, r_max, n, seed


@given(stored_spheres())
def test_overlaps_matches_all_pairs(case):
    per, L, ratio, r_max, n, seed = case
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 1, 3)
    rad = rng.uniform(r_max / ratio, r_max, n)
    pos = lo + rng.random((n, 3)) * L
    index = D.plan_index(r_max, r_max / ratio, L)
    nxt = np.empty(n, np.int64)
    sph = K.Spheres(pos, rad, nxt)
    K._build(n, sph, index.grid, lo)
    assert index.lev_cnt.sum() == n
    box = K.Cuboid(lo, L, np.array(per, np.bool_), np.zeros(3))
    for _ in range(40):
        c = lo + rng.random(3) * L
        r = rng.uniform(r_max / ratio, r_max)
        got = K._overlaps(c[0], c[1], c[2], r, sph, index.grid, box)
        assert got == overlaps_twin(c, r, pos, rad, L, per)


def test_plan_index_levels_and_cell_sizes():
    L = np.array([1.0, 2.0, 0.5])
    ix = D.plan_index(0.05, 0.005, L)
    assert ix.lev_R.size == 4                      # 0.05, 0.025, 0.0125, 0.00625
    assert np.all(ix.lev_h >= 2 * ix.lev_R[:, None] - 1e-15)
    assert np.allclose(ix.lev_h * ix.lev_n, L)     # cells tile each axis exactly
    one = D.plan_index(0.04, 0.02, L)
    assert one.lev_R.size == 1
    capped = D.plan_index(1e-4, 1e-4, L, max_cells=1000)
    assert capped.cells <= 1000


# --- the whole loop ---------------------------------------------------------------------
CASES = [
    # lo, L, periodic, radius law (low, high), target fraction, redraw, bitmap used
    ((0, 0, 0), (1.0, 1.0, 1.0), (False, False, False), (0.05, 0.1), 0.25, False, True),
    ((-0.3, 0.2, 1.0), (1.2, 0.8, 1.0), (True, False, True), (0.06, 0.1), 0.3, False, True),
    ((-0.3, 0.2, 1.0), (1.2, 0.8, 1.0), (True, False, True), (0.03, 0.12), 0.25, False, False),
    ((0, 0, 0), (1.0, 1.0, 1.0), (True, True, True), (0.02, 0.2), 0.3, True, False),
    ((0, 0, 0), (0.6, 0.6, 2.0), (False, False, False), (0.1, 0.1), 0.45, False, True),
]


@pytest.mark.parametrize("lo, L, per, law, phi, redraw, bitmap", CASES)
def test_run_rsa_equals_python_twin(monkeypatch, lo, L, per, law, phi, redraw, bitmap):
    # tiny chunks: every refill path runs (radii, uniforms) in a short test
    monkeypatch.setattr(D, "RADIUS_CHUNK", 7)
    monkeypatch.setattr(D, "UNIFORM_CHUNK", 50)
    monkeypatch.setattr(D, "VOXEL_ACCEPTANCE", 0.5)   # build the bitmap early
    V = float(np.prod(L))

    def make(seed):
        rng = np.random.default_rng(seed)
        if law[0] == law[1]:
            return rng, (lambda n: np.full(n, law[0]))
        return rng, (lambda n: rng.uniform(law[0], law[1], n))

    rng, sample = make(3)
    res = D.run_rsa(np.array(lo, float), np.array(L, float), per, sample, rng,
                    target_volume=phi * V, max_failures=300, redraw_radius=redraw,
                    r_bound=law[1])
    rng, sample = make(3)
    pos, rad, reason, attempts = rsa_twin(lo, L, per, sample, rng, phi * V, 300, redraw)
    assert (res.voxels > 0) == bitmap          # the exclusion bitmap in use (or not)
    assert res.reason == reason
    assert res.attempts == attempts
    np.testing.assert_array_equal(res.radii, rad)
    np.testing.assert_array_equal(res.positions, pos)
    assert len(rad) > 5


def test_run_rsa_rebuilds_index_for_unbounded_law(monkeypatch):
    """A law without bounds: larger radii arrive later and the index grows; smaller ones
    and the exclusion bitmap is rebuilt for them."""
    monkeypatch.setattr(D, "RADIUS_CHUNK", 5)
    monkeypatch.setattr(D, "UNIFORM_CHUNK", 64)
    monkeypatch.setattr(D, "VOXEL_ACCEPTANCE", 1.0)
    L = np.ones(3)
    plans = []
    real_plan = D.plan_voxels
    monkeypatch.setattr(D, "plan_voxels", lambda *a, **k: plans.append(a[0]) or real_plan(*a, **k))

    def make():
        rng = np.random.default_rng(11)
        return rng, (lambda n: 0.03 * rng.lognormal(0.0, 0.15, n))

    rng, sample = make()
    res = D.run_rsa(np.zeros(3), L, (False,) * 3, sample, rng, target_volume=0.2,
                    max_failures=300)
    monkeypatch.setattr(D, "plan_voxels", real_plan)
    rng, sample = make()
    pos, rad, reason, _ = rsa_twin(np.zeros(3), L, (False,) * 3, sample, rng, 0.2, 300)
    assert res.rebuilds >= 2 and res.voxels > 0
    assert len(plans) >= 2 and plans[-1] < plans[0]    # bitmap rebuilt for a smaller radius
    np.testing.assert_array_equal(res.positions, pos)
    np.testing.assert_array_equal(res.radii, rad)


def test_max_spheres_and_non_box_pending_path():
    """The domain-check path (``contains`` callback) gives the same spheres as a twin
    that rejects centres outside a ball."""
    R = 0.5
    centre = np.full(3, 0.5)

    def contains(x, r):
        return np.linalg.norm(x - centre, axis=1) <= R - r

    def sd(x):
        return np.linalg.norm(x - centre, axis=1) - R

    rng = np.random.default_rng(5)
    res = D.run_rsa(np.zeros(3), np.ones(3), (False,) * 3, lambda n: np.full(n, 0.05), rng,
                    target_volume=1.0, max_failures=200, max_spheres=40,
                    contains=contains, signed_distance=sd)
    assert res.reason == "max_spheres" and len(res.radii) == 40
    assert np.all(contains(res.positions, res.radii))
    assert res.domain_checks >= 40
    d = np.linalg.norm(res.positions[:, None] - res.positions[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 0.1


# --- the exclusion bitmap ----------------------------------------------------------------
@given(stored_spheres())
def test_marked_voxels_lie_wholly_within_the_exclusion_ball(case):
    """Every marked voxel (all 8 corners, nearest periodic image) is closer than
    r_j + r_lo to the centre of the one sphere marked: a candidate there must overlap."""
    per, L, ratio, r_max, _, seed = case
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 1, 3)
    r_lo = r_max / ratio
    vx = D.plan_voxels(r_lo, r_max, L, max_voxels=40**3)
    if not vx.on:
        return
    c = lo + rng.random(3) * L
    rj = rng.uniform(r_lo, r_max)
    K._mark(c[0], c[1], c[2], rj, vx.bitmap(0.0), lo, np.array(per))
    bits = np.unpackbits(vx.bits, bitorder="little")[: int(np.prod(vx.n))].reshape(tuple(vx.n))
    idx = np.argwhere(bits)
    for corner in itertools.product((0, 1), repeat=3):
        p = lo + (idx + np.array(corner)) * vx.s
        d = p - c
        d = np.where(per, d - L * np.round(d / L), d)
        assert np.all(np.linalg.norm(d, axis=1) < rj + r_lo)
    # and it does block something when the voxels are small against the sphere
    if np.all(vx.s * np.sqrt(3) < 0.5 * (rj + r_lo)):
        assert idx.size > 0


@pytest.mark.parametrize("per", [(False,) * 3, (True,) * 3, (True, False, True)])
def test_bitmap_never_changes_the_packing(per):
    L = np.array([1.0, 0.8, 1.2])
    out = []
    for voxels in (True, False):
        rng = np.random.default_rng(2)
        res = D.run_rsa(np.array([0.1, -0.2, 0.3]), L, per, lambda n: rng.uniform(0.02, 0.05, n),
                        rng, target_volume=0.3 * L.prod(), max_failures=20_000, r_floor=0.02,
                        r_bound=0.05, voxels=voxels)
        out.append(res)
    assert out[0].voxels > 0 and out[1].voxels == 0
    np.testing.assert_array_equal(out[0].positions, out[1].positions)
    assert out[0].attempts == out[1].attempts and len(out[0].radii) > 1000


def test_index_replanned_when_a_level_crowds(monkeypatch):
    """The first radii say small spheres are rare, then they are all small: the level of
    small spheres fills far beyond the cells planned for it and the index is re-planned."""
    monkeypatch.setattr(D, "RADIUS_CHUNK", 50)
    monkeypatch.setattr(D, "UNIFORM_CHUNK", 200)

    def make():
        rng = np.random.default_rng(4)
        calls = [0]

        def sample(n):
            calls[0] += 1
            if calls[0] == 1:
                return np.r_[0.012, np.full(n - 1, 0.05)]
            return rng.uniform(0.012, 0.02, n)
        return rng, sample

    rng, sample = make()
    res = D.run_rsa(np.zeros(3), np.ones(3), (True,) * 3, sample, rng, target_volume=0.05,
                    max_failures=400, r_bound=0.05)
    rng, sample = make()
    pos, rad, reason, _ = rsa_twin(np.zeros(3), np.ones(3), (True,) * 3, sample, rng, 0.05, 400)
    assert res.levels >= 3 and res.rebuilds >= 1 and len(rad) > 300
    np.testing.assert_array_equal(res.positions, pos)
    np.testing.assert_array_equal(res.radii, rad)
