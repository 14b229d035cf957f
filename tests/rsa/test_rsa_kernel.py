"""The RSA kernels against slow, obviously-correct NumPy twins.

* ``_overlaps`` (hierarchical cell lists, periodic wrap) against all pairs over all
  periodic images;
* the whole attempt loop (``run_rsa`` with ``skip=False``) against a pure-Python
  take-and-place that draws the same random numbers in the same order and checks every
  placed sphere: the two must give the same packing bit for bit;
* the exclusion bitmap's voxels and the level map's levels against the distances they
  claim, the level map's free counts against a recount;
* the skipping loop (another use of the random numbers) against the plain one in law: from
  one frozen packing, the attempts to place the next sphere and where it goes; over many
  seeds, what a whole run reaches;
* the rule that builds the level map: its forecast on an exponential law of acceptance,
  its decisions on the measured chunks of the benchmark's cases, and a run for which it
  never fires is the plain loop's bit for bit.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.stats
from hypothesis import given
from hypothesis import strategies as st

from porosim_rsa import _driver as D
from porosim_rsa import _kernels as K
from porosim_rsa import _levels as LV
from porosim_rsa import _skip as S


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
                    r_bound=law[1], skip=False)
    rng, sample = make(3)
    pos, rad, reason, attempts = rsa_twin(lo, L, per, sample, rng, phi * V, 300, redraw)
    assert (res.voxels > 0) == bitmap          # the exclusion map in use (or not)
    assert res.reason == reason
    assert res.attempts == attempts
    np.testing.assert_array_equal(res.radii, rad)
    np.testing.assert_array_equal(res.positions, pos)
    assert len(rad) > 5


def test_run_rsa_rebuilds_index_for_unbounded_law(monkeypatch):
    """A law without bounds: larger radii arrive later and the index grows; smaller ones
    and the exclusion map is rebuilt for them."""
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
                    max_failures=300, skip=False)
    monkeypatch.setattr(D, "plan_voxels", real_plan)
    rng, sample = make()
    pos, rad, reason, _ = rsa_twin(np.zeros(3), L, (False,) * 3, sample, rng, 0.2, 300)
    assert res.rebuilds >= 2 and res.voxels > 0
    assert len(plans) >= 2 and plans[-1] < plans[0]    # map rebuilt for a smaller radius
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


# --- the level map ----------------------------------------------------------------------
@given(stored_spheres())
def test_voxel_levels_lie_wholly_within_the_exclusion_ball(case):
    """A voxel of level q blocks every radius r of a higher level, the lowest of them
    r_lo + q dr: all its 8 corners (nearest periodic image) are closer than rj + r_lo + q dr
    to the centre of the one sphere marked, so a candidate there must overlap."""
    per, L, ratio, r_max, _, seed = case
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 1, 3)
    r_lo = r_max / ratio
    vx = D.plan_levels(r_lo, r_max, L, max_voxels=40**3, r_hi=r_max)
    if not vx.on:
        return
    c = lo + rng.random(3) * L
    rj = rng.uniform(r_lo, r_max)
    LV._mark(c[0], c[1], c[2], rj, vx.level_map(0.0), lo, np.array(per))
    lev = vx.lev.reshape(tuple(vx.n))
    idx = np.argwhere(lev < LV.LEVEL_FREE)
    reach = rj + r_lo + lev[tuple(idx.T)] * vx.dr
    for corner in itertools.product((0, 1), repeat=3):
        p = lo + (idx + np.array(corner)) * vx.s
        d = p - c
        d = np.where(per, d - L * np.round(d / L), d)
        assert np.all(np.linalg.norm(d, axis=1) < reach)
    # the level of a radius: blocked exactly where the voxel's level is lower
    bm = vx.level_map(0.0)
    for r in (r_lo, 0.5 * (r_lo + r_max), r_max, 2 * r_max):
        q = LV.radius_level(r, bm)
        assert 1 <= q <= LV.LEVEL_FREE and r >= r_lo + (q - 1) * vx.dr - 1e-12 * r_max
    # and it does block something when the voxels are small against the sphere
    if np.all(vx.s * np.sqrt(3) < 0.5 * (rj + r_lo)):
        assert np.any(lev == 0)


@pytest.mark.parametrize("per", [(False,) * 3, (True, False, True)])
def test_free_counts_follow_the_marks(per):
    """Marking spheres one by one keeps each radius class's count of free core voxels
    equal to a recount, and the core lies where the largest sphere fits."""
    lo, L = np.array([0.1, -0.2, 0.3]), np.array([1.0, 0.8, 1.2])
    per = np.array(per)
    pad = 4.0 * np.spacing(np.maximum(np.abs(lo), np.abs(lo + L)))
    vx = D.plan_levels(0.03, 0.04, L, r_hi=0.06)
    vx.set_core(lo, pad, L, per, 0.06)
    vx.lev[:] = LV.LEVEL_FREE
    vx.build_free(0.0)
    rng = np.random.default_rng(7)
    for a in range(3):
        c0 = lo[a] + vx.core[0, a] * vx.s[a]
        c1 = lo[a] + vx.core[1, a] * vx.s[a]
        if per[a]:
            assert vx.core[0, a] == 0 and vx.core[1, a] == vx.n[a]
        else:
            assert c0 >= lo[a] + 0.06 + pad[a] and c1 <= lo[a] + L[a] - 0.06 - pad[a]
            assert c0 - vx.s[a] < lo[a] + 0.06 + pad[a]      # and no voxel more
    for _ in range(60):
        x = lo + rng.random(3) * L
        LV._mark(x[0], x[1], x[2], rng.uniform(0.03, 0.06), vx.level_map(0.0), lo, per)
    counted = vx.cnt[0].copy()
    vx.build_free(0.0)
    np.testing.assert_array_equal(counted, vx.cnt[0])
    assert counted[0] > counted[-1] > 0


@pytest.mark.parametrize("per", [(False,) * 3, (True,) * 3, (True, False, True)])
def test_map_never_changes_the_packing(per):
    L = np.array([1.0, 0.8, 1.2])
    out = []
    for voxels in (True, False):
        rng = np.random.default_rng(2)
        res = D.run_rsa(np.array([0.1, -0.2, 0.3]), L, per, lambda n: rng.uniform(0.02, 0.05, n),
                        rng, target_volume=0.3 * L.prod(), max_failures=20_000, r_floor=0.02,
                        r_bound=0.05, voxels=voxels, skip=False)
        out.append(res)
    assert out[0].voxels > 0 and out[1].voxels == 0
    np.testing.assert_array_equal(out[0].positions, out[1].positions)
    assert out[0].attempts == out[1].attempts and len(out[0].radii) > 1000


# --- skipping the certain failures: the same law -----------------------------------------
def frozen_bed(per):
    """A bed near saturation for its largest spheres (radii in [0.04, 0.06], box 1.6 x 1.4
    x 1.8 at lo = (0.1, -0.2, 0.3)) with its index and map, ready for one more sphere."""
    lo, L = np.array([0.1, -0.2, 0.3]), np.array([1.6, 1.4, 1.8])
    rng = np.random.default_rng(1)
    res = D.run_rsa(lo, L, per, lambda n: rng.uniform(0.04, 0.06, n), rng,
                    target_volume=0.27 * L.prod(), max_failures=10**6, r_floor=0.04,
                    r_bound=0.06, skip=False)
    n = len(res.radii)
    pos, rad = np.zeros((n + 1, 3)), np.zeros(n + 1)
    pos[:n], rad[:n] = res.positions, res.radii
    sph = K.Spheres(pos, rad, np.empty(n + 1, np.int64))
    index = D.plan_index(0.06, 0.04, L, sample=rad[:n], expected=n)
    K._build(n, sph, index.grid, lo)
    pad = 4.0 * np.spacing(np.maximum(np.abs(lo), np.abs(lo + L)))
    box = K.Cuboid(lo, L, np.array(per), pad)
    vx = D.plan_levels(0.04, 0.05, L, r_hi=0.06)
    vx.set_core(lo, pad, L, np.array(per), 0.06)
    LV._mark_all(n, sph, vx.level_map(0.0), lo, np.array(per))
    vx.build_free(0.0)
    return n, sph, index, box, vx


@pytest.mark.parametrize("per", [(False,) * 3, (True,) * 3])
def test_skipping_places_the_next_sphere_with_the_same_law(per):
    """From one frozen bed, 2000 times each: the plain loop and the skipping loop try to
    place one sphere of radius 0.045 (one attempt in about 35-70 succeeds). The number of
    attempts (geometric) and where the sphere goes (uniform in the free space) must follow
    the same law: two-sample KS tests at the 0.1 % level on attempts and each coordinate,
    and the mean attempts within 4 standard errors. Seeds are fixed, so the test never
    flickers. Its power, measured by planting errors in the skipping loop: leaving out the
    shell between the core and the walls fails it, and so does counting the free core
    volume 1.3x (walls) or 1.15x (periodic, no shell) too large; errors of a few per cent
    would need some 10^4 repeats to show."""
    n, sph, index, box, vx = frozen_bed(per)
    lim = K.Limits(K.MODE_BOX, False, math.inf, 10**7, n + 1, 2**62)
    radii = np.full(4, 0.045)
    state = (index.head, index.lev_cnt, vx.lev, vx.free, vx.cnt)
    keep = [a.copy() for a in state]
    out = {}
    maps = {"plain": D.Voxels.off().bitmap(0.0), "skip": vx.level_map(0.0)}
    for name, run in (("plain", K._rsa_run), ("skip", S._rsa_skip)):
        rng = np.random.default_rng(11)
        att, where, skipped = [], [], 0
        for _ in range(2000):
            st = K.new_state()
            st["n"] = n
            u = rng.random((4096, 3))
            run(st, sph, index.grid, box, maps[name],
                K.Draws(radii, u, np.empty((0, 3)), np.empty(0)), lim)
            assert st["code"][0] == K.STOP_SPHERES
            att.append(int(st["attempts"][0]))
            where.append(sph.pos[n].copy())
            skipped += int(st["skipped"][0])
            for a, b in zip(state, keep):      # back to the frozen bed
                a[...] = b
        out[name] = np.array(att), np.array(where), skipped
    (a0, x0, s0), (a1, x1, s1) = out["plain"], out["skip"]
    assert s0 == 0 and s1 > 0.5 * a1.sum()          # most attempts were skipped
    assert scipy.stats.ks_2samp(a0, a1).pvalue > 1e-3
    for k in range(3):
        assert scipy.stats.ks_2samp(x0[:, k], x1[:, k]).pvalue > 1e-3
    se = math.sqrt(a0.var() / len(a0) + a1.var() / len(a1))
    assert abs(a0.mean() - a1.mean()) < 4 * se
    assert 10 < a0.mean() < 500


def test_skipping_reaches_the_same_outcome_in_law(monkeypatch):
    """Whole runs to saturation (walls, radii in [0.05, 0.08], 300 consecutive failures),
    150 seeds each with and without skipping: the number of spheres, the fraction reached
    and the attempts must agree in law (two-sample KS at the 0.1 % level, means within 4
    standard errors). ``skip=True``: the level map is built as soon as the bitmap has run
    a chunk."""
    monkeypatch.setattr(D, "UNIFORM_CHUNK", 256)
    monkeypatch.setattr(D, "VOXEL_ACCEPTANCE", 0.6)
    rows = {True: [], False: []}
    for skip in (True, False):
        for seed in range(150):
            rng = np.random.default_rng(1000 + seed)
            res = D.run_rsa(np.zeros(3), np.ones(3), (False,) * 3,
                            lambda n: rng.uniform(0.05, 0.08, n), rng, target_volume=1.0,
                            max_failures=300, r_floor=0.05, r_bound=0.08, skip=skip)
            assert (res.levels_at > 0) == skip
            rows[skip].append((len(res.radii), res.volume, res.attempts, res.skipped))
    a, b = np.array(rows[True]), np.array(rows[False])
    assert b[:, 3].sum() == 0 and a[:, 3].sum() > 0.3 * a[:, 2].sum()
    for k in range(3):
        assert scipy.stats.ks_2samp(a[:, k], b[:, k]).pvalue > 1e-3
        se = math.sqrt(a[:, k].var() / len(a) + b[:, k].var() / len(b))
        assert abs(a[:, k].mean() - b[:, k].mean()) < 4 * se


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
                    max_failures=400, r_bound=0.05, skip=False)
    rng, sample = make()
    pos, rad, reason, _ = rsa_twin(np.zeros(3), np.ones(3), (True,) * 3, sample, rng, 0.05, 400)
    assert res.levels >= 3 and res.rebuilds >= 1 and len(rad) > 300
    np.testing.assert_array_equal(res.positions, pos)
    np.testing.assert_array_equal(res.radii, rad)


# --- when the level map is built -----------------------------------------------------------
def test_forecast_of_the_attempts_left_on_an_exponential_acceptance():
    """Acceptance a(v) = a(v0) exp(-(v - v0) / lam) in the volume v placed, spheres of
    volume 1: the attempts from v to the target T are the integral of 1 / a, (lam / a(v))
    (exp((T - v) / lam) - 1); the forecast from two chunks of such a law finds it, capped at
    FORECAST_CAP times what the present acceptance alone gives."""
    T = 3000.0
    # chunks of 1000 attempts: the mid-chunk volumes are 900 and 1100, the acceptance halves
    p = D.Chunk(1, 1000, 200, 0, True, 1000.0, T, 1000)
    c = D.Chunk(2, 1000, 100, 0, True, 1150.0, T, 1150)
    m0, m1 = 1000.0 - 100.0, 1150.0 - 50.0
    lam_seen = (m1 - m0) / math.log(2.0)
    exact = lam_seen / 0.1 * math.expm1((T - 1150.0) / lam_seen)
    stay = (T - 1150.0) / 0.1
    assert D.attempts_left(p, c, 10) == pytest.approx(min(exact, D.FORECAST_CAP * stay))
    # a gentle fall: under the cap, the exponential forecast itself
    c2 = D.Chunk(2, 1000, 190, 0, True, 1195.0, T, 1195)
    lam2 = ((1195.0 - 95.0) - m0) / math.log(200 / 190)
    got = D.attempts_left(p, c2, 10)
    assert got == pytest.approx(lam2 / 0.19 * math.expm1((T - 1195.0) / lam2))
    assert (T - 1195.0) / 0.19 < got < D.FORECAST_CAP * (T - 1195.0) / 0.19
    # acceptance not falling: what it gives; no target: the failure budget; none accepted: inf
    assert D.attempts_left(c, p._replace(volume=1200.0, n=1200), 10) == pytest.approx(1800.0 / 0.2)
    assert D.attempts_left(p, c._replace(target=math.inf), 12345) == 12345
    assert D.attempts_left(p, c._replace(accepted=0), 10) == math.inf


def _measured_chunk(i, acc, tested, phi, side, phi_target, n_final, bitmap=True):
    v = side**3
    return D.Chunk(i, 65536, round(acc * 65536), round(tested * 65536), bitmap, phi * v,
                   phi_target * v, round(phi / phi_target * n_final))


@pytest.mark.parametrize("name, prev, chunk, visits, voxels, build", [
    # chunks measured in benchmarks/rsa_vs_packlab.py's cases (seed 0, the bitmap loop):
    # acceptance, fraction tested, fraction reached; the level map's marking visits and voxels
    ("issue 14, chunk 3", (2, .0199, 1.0, .2391, 600e-6, .3, 14847, False),
     (3, .0101, .3079, .2527, 600e-6, .3, 14847), 497, 2406104, False),
    ("issue 14, chunk 4", (3, .0101, .3079, .2527, 600e-6, .3, 14847),
     (4, .0050, .2881, .2594, 600e-6, .3, 14847), 497, 2406104, True),
    ("monodisperse walls, chunk 12", (11, .0118, .155, .2567, 1e-3, .3, 71620),
     (12, .0108, .1520, .2585, 1e-3, .3, 71620), 272, 8120601, False),
    ("monodisperse walls, chunk 28", (27, .0036, .108, .2838, 1e-3, .3, 71620),
     (28, .0034, .1067, .2845, 1e-3, .3, 71620), 272, 8120601, False),
    ("uniform [20, 40] um, chunk 7", (6, .0227, .4934, .2319, 3e-3, .25, 53686),
     (7, .0179, .4835, .2373, 3e-3, .25, 53686), 736, 13824000, False),
])
def test_level_map_rule_on_measured_chunks(name, prev, chunk, visits, voxels, build):
    """The rule builds the map where the sweep of benchmarks/rsa_vs_packlab.py's cases
    (the map forced at chunk k = 1 ... 30) found it to pay, and only there: issue 14's case
    from chunk 2 on (0.18-0.20 s against 0.36 s never), never the monodisperse beds nor the
    wide law (+0.15 s and +0.45 s whenever built). What the map would have saved so far
    (``paid``) stays below its cost in all of them: 2 ms a chunk on the monodisperse bed
    against 0.2 s, 9 ms on the wide law against 0.45 s."""
    p, c = _measured_chunk(*prev), _measured_chunk(*chunk)
    assert D.levels_pay(p, c, visits, voxels, 100_000) is build
    # no decision without a chunk before it, nor from a chunk without the bitmap, nor
    # without a map
    assert not D.levels_pay(None, c, visits, voxels, 100_000)
    assert not D.levels_pay(p, c._replace(bitmap=False), visits, voxels, 100_000)
    assert not D.levels_pay(p, c, visits, 0, 100_000)
    # the ski-rental part: once what the map would have saved exceeds its cost, build it
    build_cost = D.LEVEL_COST_VISIT * visits * c.n + D.LEVEL_COST_VOXEL * voxels
    assert D.levels_pay(p, c, visits, voxels, 100_000, paid=1.01 * build_cost)
    assert D.levels_pay(p, c, visits, voxels, 100_000, paid=0.99 * build_cost) is build


@pytest.mark.parametrize("per", [(False,) * 3, (True,) * 3])
def test_a_run_that_never_builds_the_level_map_is_the_plain_loop_bit_for_bit(per):
    """A monodisperse bed to 0.3: the rule never builds the level map, so the default
    (skip=None) gives the packing of skip=False (the plain loop with the bitmap) exactly."""
    L = np.array([1.0, 0.8, 1.2])
    out = []
    for skip in (None, False):
        rng = np.random.default_rng(5)
        out.append(D.run_rsa(np.zeros(3), L, per, lambda n: np.full(n, 0.03), rng,
                             target_volume=0.3 * L.prod(), max_failures=20_000,
                             r_floor=0.03, r_bound=0.03, skip=skip))
    assert out[0].levels_at == 0 and out[0].skipped == 0 and out[0].voxels > 0
    np.testing.assert_array_equal(out[0].positions, out[1].positions)
    assert out[0].attempts == out[1].attempts and len(out[0].radii) > 1000


@pytest.mark.parametrize("per", [(False,) * 3, (True, False, True)])
def test_passed_fraction_is_what_the_plain_loop_would_test(per):
    """The rule's estimate of what the bitmap passes to the cell lists: on a random
    bitmap, the first m unit triples placed as the plain loop places them for radius r
    and looked up by the plain loop's own voxel test, against NumPy."""
    lo, L = np.array([0.1, -0.2, 0.3]), np.array([1.0, 0.8, 1.2])
    per = np.array(per)
    pad = 4.0 * np.spacing(np.maximum(np.abs(lo), np.abs(lo + L)))
    vx = D.plan_voxels(0.03, 0.04, L)
    rng = np.random.default_rng(3)
    vx.bits[:] = rng.integers(0, 256, vx.bits.size, dtype=np.uint8)
    u = rng.random((5000, 3))
    box = K.Cuboid(lo, L, per, pad)
    r = 0.05
    m0 = np.where(per, lo, lo + r + pad)
    m1 = np.where(per, lo + L, lo + L - r - pad)
    x = np.minimum(m0 + u[:3000] * (m1 - m0), m1)
    x = np.where(per & (x >= lo + L), lo, x)
    i = np.clip(np.floor((x - lo) / vx.s).astype(np.int64), 0, vx.n - 1)
    k = (i[:, 0] * vx.n[1] + i[:, 1]) * vx.n[2] + i[:, 2]
    marked = (vx.bits[k >> 3] >> (k & 7)) & 1
    got = K.passed_fraction(vx.bitmap(0.0), box, u, r, 3000)
    assert got == pytest.approx(1.0 - marked.mean(), abs=1e-12)
    assert 0.3 < got < 0.7
    assert K.passed_fraction(vx.bitmap(0.0), box, u, 0.7, 3000) == 0.0   # fits nowhere


def test_level_map_rebuilt_for_a_smaller_radius(monkeypatch):
    """A law without a lower bound in the skipping loop: a radius below the level map's
    r_lo stops the loop, the map is rebuilt for it (or the bitmap loop takes over if the
    map would be off), and the packing stays inside the box and overlap-free."""
    from scipy.spatial import cKDTree
    monkeypatch.setattr(D, "RADIUS_CHUNK", 5)
    monkeypatch.setattr(D, "UNIFORM_CHUNK", 256)
    monkeypatch.setattr(D, "VOXEL_ACCEPTANCE", 1.0)
    rng = np.random.default_rng(11)
    plans = []
    real_plan = D.plan_levels
    monkeypatch.setattr(D, "plan_levels", lambda *a, **k: plans.append(a[0]) or real_plan(*a, **k))
    res = D.run_rsa(np.zeros(3), np.ones(3), (False,) * 3,
                    lambda n: 0.03 * rng.lognormal(0.0, 0.1, n), rng, target_volume=0.25,
                    max_failures=2000, skip=True)
    assert res.levels_at > 0 and res.skipped > 0
    assert len(plans) >= 2 and min(plans[1:]) < plans[0]     # rebuilt for a smaller radius
    p, r = res.positions, res.radii
    assert np.all(p - r[:, None] >= 0) and np.all(p + r[:, None] <= 1)
    pairs = cKDTree(p).query_pairs(2 * r.max(), output_type="ndarray")
    d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    assert np.all(d >= r[pairs[:, 0]] + r[pairs[:, 1]]) and len(r) > 500
