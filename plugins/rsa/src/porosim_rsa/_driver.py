"""Python driver of the RSA attempt loop: batches of random numbers in, spheres out.

Works on plain arrays and callables (no porosim objects), so the kernels can be tested
on their own. All random numbers come from one ``numpy.random.Generator`` in a fixed
order (radii in chunks, unit triples for centres in chunks), so a seed fixes the packing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from porosim.jit import KernelClock

from . import _kernels as K
from . import _levels as V
from . import _skip as S

#: Size ratio between the radius bounds of consecutive index levels.
LEVEL_RATIO = 2.0
#: Most levels in the index (the last one takes every smaller sphere).
MAX_LEVELS = 8
#: Most cells of one level's grid (cells then grow beyond 2 R).
MAX_CELLS_PER_LEVEL = 1 << 21
#: Cells per expected sphere at least, on levels that expect few spheres.
CELLS_PER_SPHERE = 2.0
#: Unit triples drawn per chunk (one kernel call per chunk).
UNIFORM_CHUNK = 1 << 16
#: Radii drawn per chunk.
RADIUS_CHUNK = 1 << 14
#: Voxel side of the exclusion bitmap and map = (r_lo + mean radius) / this.
VOXELS_PER_RADIUS = 4.0
#: Voxel side of the level map = (r_lo + mean radius) / this.
LEVEL_VOXELS_PER_RADIUS = 4.0
#: The bitmap is built once the acceptance over a chunk of attempts falls below this
#: (before, most attempts succeed and marking would cost more than it saves).
VOXEL_ACCEPTANCE = 0.15
#: Most voxels in the exclusion bitmap (one bit each: 2**28 bits = 32 MiB).
MAX_VOXELS = 1 << 28
#: Radius classes of the skipping loop, each with its list of free voxels: a candidate
#: draws from the list of its class, so more classes leave fewer certain failures to draw.
RADIUS_CLASSES = 6
#: Measured costs (s) that decide when the level map is built (:func:`levels_pay`,
#: docs/plugins/rsa.md): marking a sphere into the level map, per voxel it visits ...
LEVEL_COST_VISIT = 9e-9
#: ... building the free lists of the skipping loop, per voxel ...
LEVEL_COST_VOXEL = 6e-9
#: ... marking a sphere into the bitmap (which the level map's marking replaces) ...
BITMAP_COST_SPHERE = 1.4e-6
#: ... and the saving of the skipping loop per attempt that reached the cell lists in the
#: bitmap loop (measured 230 ns on the monodisperse bed, 410 ns on issue 14's case, about
#: 500 ns on the wide law: the lower end, so that a monodisperse bed keeps the bitmap).
LEVEL_SAVES_TESTED = 300e-9
#: The forecast of the attempts left is at most this many times the forecast at the
#: present acceptance (:func:`attempts_left`).
FORECAST_CAP = 3.0
#: Unit triples of a chunk placed to estimate what the bitmap passes (:class:`Chunk`; each
#: costs about 75 ns, a cache miss in the bitmap; the fraction to +-0.02 at 0.15).
TESTED_SAMPLE = 256
#: Most voxels in the map of radius levels (one byte each, 16 MiB, and up to 4 bytes each
#: per radius class in the lists of free core voxels).
MAX_LEVEL_VOXELS = 1 << 24

REASONS = {K.STOP_TARGET: "target", K.STOP_FAILURES: "max_failures",
           K.STOP_SPHERES: "max_spheres", K.STOP_ATTEMPTS: "max_attempts"}


@dataclasses.dataclass
class Index:
    """A hierarchy of cell lists (see :mod:`porosim_rsa._kernels`)."""

    head: np.ndarray
    lev_off: np.ndarray
    lev_n: np.ndarray
    lev_h: np.ndarray
    lev_R: np.ndarray
    lev_cnt: np.ndarray
    lev_plan: np.ndarray    # spheres per level the cell sizes were chosen for

    def crowded(self) -> bool:
        """Whether some level holds far more spheres than its cells were sized for."""
        coarse = np.any(self.lev_h > 2.0 * self.lev_R[:, None] * 1.01, axis=1)
        return bool(np.any(coarse & (self.lev_cnt > 4 * np.maximum(self.lev_plan, 16))))

    @property
    def cells(self) -> int:
        return int(self.head.size)

    @property
    def grid(self) -> K.Grid:
        """The cell lists as the kernels take them."""
        return K.Grid(self.head, self.lev_off, self.lev_n, self.lev_h, self.lev_R, self.lev_cnt)


def plan_index(r_max: float, r_min: float, lengths: np.ndarray,
               level_ratio: float | None = None, max_levels: int | None = None,
               max_cells: int | None = None, sample: np.ndarray | None = None,
               expected: float = 0.0) -> Index:
    """Levels with radius bounds ``r_max / level_ratio**k`` and cells >= 2 R wide.

    With a ``sample`` of radii and the ``expected`` number of spheres, a level expected to
    hold few spheres gets cells large enough for about CELLS_PER_SPHERE cells per sphere:
    a large candidate then scans a few cells of small spheres, not thousands of empty ones.
    """
    level_ratio = LEVEL_RATIO if level_ratio is None else level_ratio
    max_levels = MAX_LEVELS if max_levels is None else max_levels
    max_cells = MAX_CELLS_PER_LEVEL if max_cells is None else max_cells
    ratio = max(r_max / max(r_min, 1e-300), 1.0)
    nlev = 1 + int(math.floor(math.log(ratio) / math.log(level_ratio) - 1e-9)) if ratio > 1 else 1
    nlev = max(1, min(nlev, max_levels))
    lev_R = r_max / level_ratio ** np.arange(nlev, dtype=float)
    lev_n = np.empty((nlev, 3), np.int64)
    lev_h = np.empty((nlev, 3), float)
    plan = np.zeros(nlev)
    if sample is not None and len(sample) and expected > 0:
        k_of = np.zeros(len(sample), np.int64)
        for k in range(1, nlev):
            k_of[sample <= lev_R[k]] = k
        plan = expected * np.bincount(k_of, minlength=nlev)[:nlev] / len(sample)
    volume = float(np.prod(lengths))
    for k in range(nlev):
        h = 2.0 * lev_R[k]
        if plan[k] > 0 or sample is not None:
            h = max(h, (volume / (max(plan[k], 1.0) * CELLS_PER_SPHERE)) ** (1.0 / 3.0))
        while True:
            n = np.maximum(1, np.floor(lengths / h)).astype(np.int64)
            if int(np.prod(n)) <= max_cells:
                break
            h *= 1.25
        lev_n[k] = n
        lev_h[k] = lengths / n          # >= h: the cells tile each axis exactly
    sizes = np.prod(lev_n, axis=1)
    lev_off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    head = np.full(int(sizes.sum()), -1, np.int64)
    return Index(head, lev_off, lev_n, lev_h, lev_R, np.zeros(nlev, np.int64), plan)


@dataclasses.dataclass
class Voxels:
    """The exclusion bitmap (see :mod:`porosim_rsa._kernels`); ``on`` False: not used."""

    bits: np.ndarray
    n: np.ndarray
    s: np.ndarray
    on: bool
    r_lo: float

    @classmethod
    def off(cls) -> "Voxels":
        return cls(np.zeros(1, np.uint8), np.ones(3, np.int64), np.ones(3), False, 0.0)

    def bitmap(self, pad: float) -> K.Bitmap:
        """The bitmap as the kernels take it, with the absolute safety margin ``pad`` (m)."""
        return K.Bitmap(self.bits, self.n, self.s, self.on, self.r_lo, pad)


def plan_voxels(r_lo: float, r_mean: float, lengths: np.ndarray,
                per_radius: float | None = None, max_voxels: int | None = None) -> Voxels:
    """Voxels of side about ``(r_lo + r_mean) / per_radius`` (larger if that would exceed
    ``max_voxels``); off when they would be too coarse to block much (side > (r_lo + r_mean) / 2)
    or when ``r_lo < r_mean / 2``: the bitmap blocks only within ``r_j + r_lo`` of a centre,
    little of the exclusion zone ``r_j + r`` of a typical candidate of a wide law (measured:
    it then costs more than it saves).

    ``r_lo`` bounds every radius still to come from below; ``r_mean`` is a typical radius:
    the exclusion ball of a typical sphere, radius ``r_mean + r_lo``, is then about eight
    voxels across — fine enough to block most of it, coarse enough to mark cheaply.
    """
    per_radius = VOXELS_PER_RADIUS if per_radius is None else per_radius
    max_voxels = MAX_VOXELS if max_voxels is None else max_voxels
    s = max((r_lo + r_mean) / per_radius, (float(np.prod(lengths)) / max_voxels) ** (1.0 / 3.0))
    if not (s <= (r_lo + r_mean) / 2.0 and r_lo >= 0.5 * r_mean):
        return Voxels.off()
    while True:
        n = np.maximum(1, np.ceil(lengths / s)).astype(np.int64)
        if int(np.prod(n)) <= max_voxels:
            break
        s *= 1.02
    bits = np.zeros((int(np.prod(n)) + 7) // 8, np.uint8)
    return Voxels(bits, n, lengths / n, True, float(r_lo))


@dataclasses.dataclass
class Levels:
    """The map of radius levels and the free lists of the skipping loop (see
    :mod:`porosim_rsa._levels`, :mod:`porosim_rsa._skip`); ``on`` False: not used."""

    lev: np.ndarray
    n: np.ndarray
    s: np.ndarray
    on: bool
    r_lo: float
    dr: float
    core: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((2, 3), np.int64))
    r_core: float = 0.0
    cls: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(1, np.int64))
    free: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(1, np.int32))
    start: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2, np.int64))
    cnt: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((2, 1), np.int64))

    @classmethod
    def off(cls) -> "Levels":
        return cls(np.full(1, V.LEVEL_FREE, np.uint8), np.ones(3, np.int64), np.ones(3),
                   False, 0.0, 1.0)

    def level_map(self, pad: float) -> V.LevelMap:
        """The map as the kernels take it, with the absolute safety margin ``pad`` (m)."""
        return V.LevelMap(self.lev, self.n, self.s, self.on, self.r_lo, self.dr, pad,
                          self.core, self.r_core, self.cls, self.free, self.start, self.cnt)

    def set_core(self, lo: np.ndarray, pad: np.ndarray, lengths: np.ndarray,
                 periodic: np.ndarray, r_core: float) -> None:
        """The core: on each wall axis the voxels ``[i0, i1)`` that lie, in floating point
        as the kernels compute them, wholly within ``[lo + r + pad, hi - r - pad]`` for
        every ``r <= r_core``; every voxel on a periodic axis. The radius classes split the
        levels 1..254 evenly in RADIUS_CLASSES."""
        core = np.zeros((2, 3), np.int64)
        for a in range(3):
            n = int(self.n[a])
            if periodic[a]:
                core[:, a] = (0, n)
                continue
            s = float(self.s[a])
            m0 = float(lo[a]) + r_core + float(pad[a])
            m1 = float(lo[a]) + float(lengths[a]) - r_core - float(pad[a])
            i0 = max(0, int(math.ceil((m0 - float(lo[a])) / s)) - 1)
            while i0 <= n and float(lo[a]) + i0 * s < m0:
                i0 += 1
            i1 = min(n, int(math.floor((m1 - float(lo[a])) / s)) + 1)
            while i1 >= 0 and float(lo[a]) + i1 * s > m1:
                i1 -= 1
            core[:, a] = (i0, i1) if i1 > i0 else (0, 0)
        if np.any(core[1] <= core[0]):
            core[:] = 0
        self.core, self.r_core = core, float(r_core)
        self.cls = 1 + (np.arange(RADIUS_CLASSES) * (V.LEVEL_FREE - 2)) // RADIUS_CLASSES
        self.cnt = np.zeros((2, RADIUS_CLASSES), np.int64)

    def build_free(self, pad: float) -> None:
        """The free lists of the radius classes, from the levels."""
        self.free, self.start = S.build_free(self.level_map(pad))


def level_grid(r_lo: float, r_mean: float, lengths: np.ndarray,
               per_radius: float | None = None, max_voxels: int | None = None,
               ) -> np.ndarray | None:
    """Voxels per axis of the level map (:func:`plan_levels`), None if it would be off."""
    per_radius = LEVEL_VOXELS_PER_RADIUS if per_radius is None else per_radius
    max_voxels = MAX_LEVEL_VOXELS if max_voxels is None else max_voxels
    s = max((r_lo + r_mean) / per_radius, (float(np.prod(lengths)) / max_voxels) ** (1.0 / 3.0))
    if not (s <= (r_lo + r_mean) / 2.0 and r_lo >= 0.5 * r_mean):
        return None
    while True:
        n = np.maximum(1, np.ceil(lengths / s)).astype(np.int64)
        if int(np.prod(n)) <= max_voxels:
            return n
        s *= 1.02


def plan_levels(r_lo: float, r_mean: float, lengths: np.ndarray,
                per_radius: float | None = None, max_voxels: int | None = None,
                r_hi: float | None = None) -> Levels:
    """Voxels of side about ``(r_lo + r_mean) / per_radius`` (larger if that would exceed
    ``max_voxels``); off when they would be too coarse to block much (side > (r_lo + r_mean) / 2)
    or when ``r_lo < r_mean / 2``: the map's level 0 blocks only within ``r_j + r_lo`` of
    a centre, little of the exclusion zone ``r_j + r`` of a typical candidate of a wide law
    (measured with a bitmap of level 0 alone: it then costs more than it saves).

    ``r_lo`` bounds every radius still to come from below; ``r_mean`` is a typical radius:
    the exclusion ball of a typical sphere, radius ``r_mean + r_lo``, is then about eight
    voxels across — fine enough to block most of it, coarse enough to mark cheaply.
    ``r_hi`` (default ``2 r_mean``) is the largest radius the levels resolve: 254 steps
    between ``r_lo`` and ``r_hi`` (a larger radius is blocked where ``r_hi`` is).
    """
    r_hi = 2.0 * r_mean if r_hi is None else r_hi
    n = level_grid(r_lo, r_mean, lengths, per_radius, max_voxels)
    if n is None:
        return Levels.off()
    dr = max((r_hi - r_lo) / (V.LEVEL_FREE - 2), 1e-6 * max(r_hi, r_lo))
    lev = np.full(int(np.prod(n)), V.LEVEL_FREE, np.uint8)
    return Levels(lev, n, lengths / n, True, float(r_lo), float(dr))


class Chunk(NamedTuple):
    """What the plain loop did in its last chunk of UNIFORM_CHUNK attempts: the chunk's
    number ``index`` (from 1), its ``attempts``, ``accepted`` spheres, ``tested``: of its
    attempts, those the bitmap passes to the cell lists (estimated from TESTED_SAMPLE of
    the next chunk's unit triples, :func:`porosim_rsa._kernels.passed_fraction`: counting
    them in the attempt loop itself cost it 2-4 %, measured; 0 without the bitmap),
    whether the bitmap was on, and the run's solid ``volume`` (m3), ``target`` volume (m3,
    inf: none) and spheres ``n``."""

    index: int
    attempts: int
    accepted: int
    tested: int
    bitmap: bool
    volume: float
    target: float
    n: int


def attempts_left(prev: Chunk, chunk: Chunk, max_failures: int) -> float:
    """Forecast of the attempts left after ``chunk`` (the one after ``prev``).

    With ``a`` the chunk's acceptance, ``v`` the mean volume of a sphere placed and ``D``
    the volume left to the target: ``D / (v a)`` if the acceptance stayed; falling on
    exponentially in the volume placed as from ``prev``'s to ``chunk``'s (mid-chunk
    volumes ``m``, ``lam = (m - m_prev) / ln(a_prev / a)``), ``(lam / v) / a * (exp(D / lam)
    - 1)``, at most FORECAST_CAP times the former. Without a target: ``max_failures`` (the
    final run of failures alone, a lower bound)."""
    if not math.isfinite(chunk.target):
        return float(max_failures)
    a = chunk.accepted / chunk.attempts
    if a <= 0.0:
        return math.inf
    v = chunk.volume / chunk.n
    rest = max(chunk.target - chunk.volume, 0.0)
    stay = rest / (v * a)
    a0 = prev.accepted / prev.attempts
    m = chunk.volume - 0.5 * chunk.accepted * v
    m0 = prev.volume - 0.5 * prev.accepted * v
    if not (a0 > a and m > m0):
        return stay
    lam = (m - m0) / math.log(a0 / a)
    return min(lam / (v * a) * math.expm1(min(rest / lam, 700.0)), FORECAST_CAP * stay)


def levels_pay(prev: Chunk | None, chunk: Chunk, visits: float, voxels: int,
               max_failures: int, paid: float = 0.0) -> bool:
    """Whether the level map and the skipping loop pay for themselves from now on.

    They save about LEVEL_SAVES_TESTED per attempt that reaches the cell lists in the
    bitmap loop (a fraction ``tested / attempts``, with the bitmap on) over the attempts
    left (:func:`attempts_left`; the acceptance, which the bitmap does not change, from
    ``prev`` and ``chunk``); they cost marking the ``n`` spheres placed, LEVEL_COST_VISIT
    per voxel within ``r_j + r_hi`` of a centre (``visits`` such voxels a sphere),
    LEVEL_COST_VOXEL per voxel for the free lists, and for each sphere still to come its
    marking less the bitmap's (BITMAP_COST_SPHERE).
    Built when the saving forecast exceeds the cost, or when what the map would have saved
    in the bitmap chunks so far (``paid``, s) does (the ski-rental rule: whatever the
    attempts left, never more than about twice the cost of the better choice in
    hindsight). Decided from counts and the random numbers alone, so a seed still fixes
    the packing."""
    if prev is None or not chunk.bitmap or chunk.n == 0 or voxels == 0:
        return False
    left = attempts_left(prev, chunk, max_failures)
    saved = left * LEVEL_SAVES_TESTED * chunk.tested / chunk.attempts
    mark = LEVEL_COST_VISIT * visits
    to_come = min(left * chunk.accepted / chunk.attempts,
                  max(chunk.target - chunk.volume, 0.0) * chunk.n / chunk.volume)
    cost = mark * chunk.n + LEVEL_COST_VOXEL * voxels + (mark - BITMAP_COST_SPHERE) * to_come
    return saved > cost or paid > mark * chunk.n + LEVEL_COST_VOXEL * voxels


@dataclasses.dataclass
class Result:
    positions: np.ndarray
    radii: np.ndarray
    volume: float
    attempts: int
    failures: int          # consecutive failures at the stop
    reason: str            # "target", "max_failures", "max_spheres"
    rebuilds: int          # index rebuilds for a larger radius, map ones for a smaller
    kernel_time: float     # s spent in the numba attempt loop
    domain_checks: int     # calls of the domain's own contains (non-box domains)
    levels: int
    last_radius: float     # radius of the sphere being tried at the stop (nan if none)
    voxels: int            # voxels of the exclusion bitmap at the end (0: not used)
    level_voxels: int      # voxels of the level map at the end (0: not used)
    levels_at: int         # attempts when the level map was built (0: never)
    skipped: int           # attempts counted without being drawn (certain failures)


def run_rsa(lo, lengths, periodic, sample_radii: Callable[[int], np.ndarray],
            rng: np.random.Generator, *, target_volume: float, max_failures: int,
            max_spheres: int | None = None, max_attempts: int | None = None,
            redraw_radius: bool = False, r_bound: float = math.inf,
            contains: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
            signed_distance: Callable[[np.ndarray], np.ndarray] | None = None,
            r_floor: float = 0.0, voxels: bool = True, skip: bool | None = None,
            expected_count: float | None = None, progress: Callable[[float], None] | None = None,
            ) -> Result:
    """Random sequential addition in the box ``[lo, lo + lengths]``.

    A non-box domain inside that box is given by ``signed_distance`` alone (a sphere is
    inside iff the signed distance of its centre is <= -r, as the base ``Domain.contains``
    has it) or by ``signed_distance`` and ``contains`` (a domain's own test, called once
    per candidate that overlaps nothing). ``sample_radii(n)`` draws ``n`` radii;
    ``r_bound`` is an upper bound of every radius if known and ``r_floor`` a lower bound
    (the law's support). ``voxels`` allows the exclusion bitmap; it never changes the
    result. In a box without ``redraw_radius`` the level map and the skipping loop
    (:mod:`porosim_rsa._skip`: the attempts the map says must fail are counted, not drawn;
    the same law of outcomes, another use of the random numbers, so another packing for a
    seed) take over from the bitmap loop: with ``skip=None`` when :func:`levels_pay` says
    they pay, with ``skip=True`` after the first chunk the bitmap ran, never with
    ``skip=False``. Until they do, the packing is the plain loop's, bit for bit.
    ``progress(volume)`` is called after each chunk of attempts.
    """
    lo = np.ascontiguousarray(lo, dtype=float)
    L = np.ascontiguousarray(lengths, dtype=float)
    per = np.array([bool(p) for p in periodic], dtype=np.bool_)
    hi = lo + L
    # a few ulps of the coordinates: rounding of lo + r never pushes a sphere out
    pad = 4.0 * np.spacing(np.maximum(np.abs(lo), np.abs(hi)))
    if contains is not None and signed_distance is None:
        raise ValueError("contains needs signed_distance (the prefilter) too")
    box = K.Cuboid(lo, L, per, pad)
    mode = (K.MODE_BOX if signed_distance is None else
            K.MODE_SDF if contains is None else K.MODE_ASK)
    max_spheres = np.iinfo(np.int64).max if max_spheres is None else int(max_spheres)
    max_attempts = np.iinfo(np.int64).max if max_attempts is None else int(max_attempts)
    lim = K.Limits(mode, bool(redraw_radius), float(target_volume), int(max_failures),
                   max_spheres, max_attempts)

    def draw_radii() -> np.ndarray:
        q = np.ascontiguousarray(sample_radii(RADIUS_CHUNK), dtype=float)
        if q.shape != (RADIUS_CHUNK,) or not np.all(np.isfinite(q) & (q > 0)):
            raise ValueError("the radius law gave radii that are not finite and > 0")
        return q

    radii_q = draw_radii()
    if expected_count is None:
        mean_vol = float(np.mean(K.FOUR_THIRDS_PI * radii_q**3))
        # no target (saturate): RSA fills about 0.38 of a box; the arrays grow if need be
        goal = target_volume if math.isfinite(target_volume) else 0.4 * float(np.prod(L))
        expected_count = goal / mean_vol
    expected_count = min(float(expected_count), float(max_spheres))
    cap = int(min(1.15 * expected_count + 1024, 1 << 22))      # grows by doubling
    # cells: enough for the spheres expected, never more than MAX_CELLS_PER_LEVEL
    max_cells = int(min(MAX_CELLS_PER_LEVEL, max(1 << 12, 8 * expected_count)))

    def r_cap(q: np.ndarray) -> float:
        """Largest radius the index is built for: some room above the radii in sight."""
        return float(max(min(r_bound, 1.25 * q.max()), q.max()))

    index = plan_index(r_cap(radii_q), float(radii_q.min()), L, max_cells=max_cells,
                       sample=radii_q, expected=expected_count)
    vpad = 64.0 * float(np.max(np.spacing(np.maximum(np.abs(lo), np.abs(hi)))))

    def make_voxels(r_lo: float) -> Voxels:
        n = int(st["n"][0])
        vx = plan_voxels(r_lo, float(rad[:n].mean()) if n else float(radii_q.mean()), L)
        if vx.on:
            K._mark_all(n, K.Spheres(pos, rad, nxt), vx.bitmap(vpad), lo, per)
        return vx

    def make_levels(r_lo: float) -> Levels:
        n = int(st["n"][0])
        r_hi = float(index.lev_R[0])
        lv = plan_levels(r_lo, float(rad[:n].mean()) if n else float(radii_q.mean()), L,
                         r_hi=r_hi)
        if lv.on:
            lv.set_core(lo, pad, L, per, r_hi)
            V._mark_all(n, K.Spheres(pos, rad, nxt), lv.level_map(vpad), lo, per)
            lv.build_free(vpad)
        return lv

    def level_costs() -> tuple[float, int]:
        """Voxels a sphere's marking visits in the level map make_levels would build, and
        its voxels (0, 0 if it would be off)."""
        n = int(st["n"][0])
        r_mean = float(rad[:n].mean()) if n else float(radii_q.mean())
        grid = level_grid(vx_lo, r_mean, L)
        if grid is None:
            return 0.0, 0
        s = float(np.min(L / grid))
        reach = r_mean + float(index.lev_R[0])
        return K.FOUR_THIRDS_PI * (reach / s) ** 3, int(np.prod(grid))

    def replan(r_max: float, n: int) -> Index:
        sample = np.concatenate([rad[:n], radii_q])
        return plan_index(r_max, float(sample.min()), L, max_cells=max_cells, sample=sample,
                          expected=max(expected_count, 2.0 * n))

    vx = Voxels.off()           # the bitmap, built when the acceptance falls (VOXEL_ACCEPTANCE)
    lv = Levels.off()           # the level map of the skipping loop, built when it pays
    levels_ok = (bool(voxels) and skip is not False and mode == K.MODE_BOX
                 and not redraw_radius)
    flat = False                # the skipping loop runs (it reads the uniforms one by one)
    vx_lo = r_floor if r_floor > 0 else 0.9 * float(radii_q.min())
    last_n = last_attempts = chunks = levels_at = 0
    prev = None
    paid = 0.0                  # what the level map would have saved in the bitmap chunks (s)
    pos = np.empty((cap, 3))
    rad = np.empty(cap)
    nxt = np.empty(cap, np.int64)
    st = K.new_state()
    empty = np.empty((0, 3))

    def centres(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate centres uniform in the bounds and the signed distance there."""
        if mode == K.MODE_BOX:
            return empty, np.empty(0)
        X = lo + u * L
        X = np.where(per & (X >= hi), lo, X)
        return X, np.ascontiguousarray(signed_distance(X), dtype=float)

    u = rng.random((UNIFORM_CHUNK, 3))
    X, sd = centres(u)
    rebuilds = checks = 0
    kernel_time = 0.0
    while True:
        if flat != lv.on:               # the other loop reads the uniforms otherwise
            flat = lv.on
            if int(st["ui"][0]):
                u = rng.random((UNIFORM_CHUNK, 3))
                X, sd = centres(u)
                st["ui"] = 0
        clock = KernelClock().start()   # compile time stays out of kernel_time
        if flat:
            S._rsa_skip(st, K.Spheres(pos, rad, nxt), index.grid, box, lv.level_map(vpad),
                        K.Draws(radii_q, u, X, sd), lim)
        else:
            K._rsa_run(st, K.Spheres(pos, rad, nxt), index.grid, box, vx.bitmap(vpad),
                       K.Draws(radii_q, u, X, sd), lim)
        kernel_time += clock.stop()
        code = int(st["code"][0])
        if code in REASONS:
            break
        if code == K.STOP_NEED_UNIFORMS:
            u = rng.random((UNIFORM_CHUNK, 3))
            X, sd = centres(u)
            st["ui"] = 0
            if progress is not None:
                progress(float(st["volume"][0]))
            n, att = int(st["n"][0]), int(st["attempts"][0])
            if not flat:
                chunks += 1
                passed = 0
                if levels_ok and vx.on:
                    r_now = float(radii_q[min(int(st["ri"][0]), len(radii_q) - 1)])
                    passed = round((att - last_attempts) * K.passed_fraction(
                        vx.bitmap(vpad), box, u, r_now, min(TESTED_SAMPLE, len(u))))
                chunk = Chunk(chunks, att - last_attempts, n - last_n, passed,
                              vx.on, float(st["volume"][0]), float(target_volume), n)
                if vx.on:
                    paid += LEVEL_SAVES_TESTED * chunk.tested
                if levels_ok and chunk.bitmap and (skip or (prev is not None and levels_pay(
                        prev, chunk, *level_costs(), max_failures, paid))):
                    lv = make_levels(vx_lo)
                    levels_ok = False   # built, or it does not fit: do not try again
                    if lv.on:
                        vx, levels_at = Voxels.off(), att   # the bitmap is no longer kept
                elif (voxels and not vx.on and att > last_attempts
                        and (n - last_n) < VOXEL_ACCEPTANCE * (att - last_attempts)):
                    vx = make_voxels(vx_lo)
                    voxels = vx.on      # if it does not fit, do not try again
                prev = chunk
            last_n, last_attempts = n, att
            if index.crowded():         # more spheres on a level than its cells planned
                index = replan(float(index.lev_R[0]), n)
                K._build(n, K.Spheres(pos, rad, nxt), index.grid, lo)
                rebuilds += 1
        elif code == K.STOP_NEED_RADII:
            radii_q = draw_radii()
            st["ri"] = 0
        elif code == K.STOP_GROW_GRID:
            n = int(st["n"][0])
            index = replan(r_cap(radii_q[int(st["ri"][0]):]), n)
            K._build(n, K.Spheres(pos, rad, nxt), index.grid, lo)
            rebuilds += 1
        elif code == K.STOP_VOXELS:
            vx_lo = 0.9 * float(radii_q[int(st["ri"][0]):].min())
            if lv.on:
                lv = make_levels(vx_lo)
                if not lv.on:           # back to the plain loop, with the bitmap
                    vx = make_voxels(vx_lo)
            else:
                vx = make_voxels(vx_lo)
            rebuilds += 1
        elif code == K.STOP_FULL:
            cap = 2 * cap
            pos = np.concatenate([pos, np.empty_like(pos)])
            rad = np.concatenate([rad, np.empty_like(rad)])
            nxt = np.concatenate([nxt, np.empty_like(nxt)])
        elif code == K.STOP_PENDING:
            x = np.array([st["x"][0], st["y"][0], st["z"][0]])
            r = float(st["r"][0])
            checks += 1
            if bool(np.asarray(contains(x[None, :], np.array([r])))[0]):
                K._place(x[0], x[1], x[2], r, st, K.Spheres(pos, rad, nxt), index.grid, box,
                         vx.bitmap(vpad))
            else:
                K._reject(st, redraw_radius)
        else:  # pragma: no cover - a kernel bug
            raise RuntimeError(f"rsa kernel returned unknown stop code {code}")
        st["code"] = 0
    if progress is not None:
        progress(float(st["volume"][0]))
    n, ri = int(st["n"][0]), int(st["ri"][0])
    last = float(radii_q[ri]) if ri < len(radii_q) else math.nan
    return Result(positions=pos[:n].copy(), radii=rad[:n].copy(), volume=float(st["volume"][0]),
                  attempts=int(st["attempts"][0]), failures=int(st["fails"][0]), reason=REASONS[code],
                  rebuilds=rebuilds, kernel_time=kernel_time, domain_checks=checks,
                  levels=int(index.lev_R.size), last_radius=last,
                  voxels=int(vx.n.prod()) if vx.on else 0,
                  level_voxels=int(lv.n.prod()) if lv.on else 0, levels_at=levels_at,
                  skipped=int(st["skipped"][0]))
