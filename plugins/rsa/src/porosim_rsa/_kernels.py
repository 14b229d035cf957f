"""Numba kernels of random sequential addition on plain arrays (lengths in metres).

The spatial index is a hierarchy of cell lists ("levels"). Level ``k`` holds the spheres
whose radius lies in ``(R[k+1], R[k]]`` (the last level holds everything at or below
``R[-1]``), on a grid whose cells are at least ``2 R[k]`` wide. A candidate of radius
``r`` looks, on each level, at the cells within ``r + R[k]`` of its centre: every sphere
that could overlap it is seen, whatever the size ratio, and a small candidate never
scans the many small spheres that a single grid sized for the largest sphere would put
in each cell. Each cell is a singly linked list (``head`` per cell, ``nxt`` per sphere),
so an insertion costs O(1).

Periodic axes wrap: distances use the minimum image and the cell range wraps around.

An exclusion bitmap speeds up the rejections, which are most attempts once the packing
fills: the bounding box is cut into small voxels, and a voxel is marked when every point
of it lies closer than ``r_j + r_lo`` (minus a safety margin) to the centre of a placed
sphere ``j``, where ``r_lo`` is a lower bound of every radius still to come. A candidate
centre in a marked voxel overlaps sphere ``j`` whatever its radius, so it is rejected
with one memory read. The bitmap only ever rejects candidates the cell lists would reject
too: the packing is the same with or without it, bit for bit. (The finer map of radius
levels that the skipping loop of a box uses is :mod:`porosim_rsa._levels`.)

State travels in named records (numba compiles a namedtuple of arrays into a struct and
reads its fields by name, at no cost): :class:`Spheres` (the placed spheres), :class:`Grid`
(the cell lists), :class:`Cuboid` (the bounding box), :class:`Bitmap` (the exclusion
bitmap), :class:`Draws` (the random numbers of one chunk) and :class:`Limits` (the stop
conditions). The counters shared by Python and the attempt loop (``_rsa_run``) are one
record of the structured dtype :data:`STATE`: spheres placed ``n``, index of the current
radius in the radius queue ``ri``, index of the next unit triple ``ui``, consecutive
failures ``fails``, attempts so far ``attempts`` (of which ``skipped`` were counted without
being drawn, see :mod:`porosim_rsa._skip`), stop code ``code`` (``STOP_*``), solid volume
placed ``volume`` (m3) and, after ``STOP_PENDING``, the candidate ``x, y, z, r``
waiting for the domain's own ``contains`` test.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

STOP_TARGET = 1       # the target solid volume is reached
STOP_FAILURES = 2     # max_failures consecutive failed attempts
STOP_SPHERES = 3      # max_spheres placed
STOP_ATTEMPTS = 4     # max_attempts attempts in total
STOP_NEED_UNIFORMS = 5
STOP_NEED_RADII = 6
STOP_FULL = 7         # the position arrays are full: grow them
STOP_PENDING = 8      # a candidate overlaps nothing: the caller checks domain.contains
STOP_GROW_GRID = 9    # the next radius exceeds the largest radius the index was built for
STOP_VOXELS = 10      # the next radius is below the bitmap's lower bound r_lo: rebuild it

MODE_BOX = 0          # the domain is its bounding box
MODE_SDF = 1          # inside iff signed_distance(centre) <= -r (the base Domain.contains)
MODE_ASK = 2          # the domain's own contains decides (STOP_PENDING)

FOUR_THIRDS_PI = 4.0 / 3.0 * math.pi

#: The counters of one run (one record; see the module docstring). The skipping loop's
#: counter comes last: fields placed before ``code`` and ``volume`` cost the plain loop 2-4 %
#: (measured; its hot fields then no longer share the record's first 64 bytes).
STATE = np.dtype([("n", np.int64), ("ri", np.int64), ("ui", np.int64), ("fails", np.int64),
                  ("attempts", np.int64), ("code", np.int64), ("volume", np.float64),
                  ("x", np.float64), ("y", np.float64), ("z", np.float64), ("r", np.float64),
                  ("skipped", np.int64)])


def new_state() -> np.ndarray:
    """A zeroed :data:`STATE` array of one record (index it by field name)."""
    return np.zeros(1, dtype=STATE)


class Spheres(NamedTuple):
    """Placed spheres: centres ``pos`` (cap, 3) m, radii ``rad`` (cap,) m, and ``nxt``
    (cap,) the next sphere in the same cell (-1 ends a list)."""

    pos: np.ndarray
    rad: np.ndarray
    nxt: np.ndarray


class Grid(NamedTuple):
    """The hierarchy of cell lists: ``head`` (cells,) first sphere of each cell; per level
    ``k`` its first cell ``lev_off``, cells per axis ``lev_n`` (3,), cell sides ``lev_h``
    (3,) m, radius bound ``lev_R`` m and sphere count ``lev_cnt``."""

    head: np.ndarray
    lev_off: np.ndarray
    lev_n: np.ndarray
    lev_h: np.ndarray
    lev_R: np.ndarray
    lev_cnt: np.ndarray


class Cuboid(NamedTuple):
    """The bounding box: lower corner ``lo`` (3,) m, side lengths ``L`` (3,) m, periodic
    axes ``per`` (3,) bool, and ``pad`` (3,) m, a few ulps kept from the walls."""

    lo: np.ndarray
    L: np.ndarray
    per: np.ndarray
    pad: np.ndarray


class Bitmap(NamedTuple):
    """The exclusion bitmap: ``bits`` (one per voxel), voxels per axis ``n`` (3,), voxel
    sides ``s`` (3,) m, ``on`` (False: unused), the radius lower bound ``r_lo`` m it was
    built for and the absolute safety margin ``pad`` m."""

    bits: np.ndarray
    n: np.ndarray
    s: np.ndarray
    on: bool
    r_lo: float
    pad: float


class Draws(NamedTuple):
    """Random numbers of one chunk: the radius queue ``radii`` (m), unit triples ``u``
    (M, 3), and (non-box modes) candidate centres ``X`` (M, 3) m with the domain's signed
    distance ``sd`` (M,) m there."""

    radii: np.ndarray
    u: np.ndarray
    X: np.ndarray
    sd: np.ndarray


class Limits(NamedTuple):
    """How the attempt loop decides: ``mode`` (``MODE_*``), ``redraw`` (a new radius after
    every failure), and the stop conditions ``target_volume`` (m3), ``max_failures``,
    ``max_spheres``, ``max_attempts``."""

    mode: int
    redraw: bool
    target_volume: float
    max_failures: int
    max_spheres: int
    max_attempts: int


@numba.njit(cache=True, inline="always")
def _level_of(r, lev_R):
    k = 0
    nlev = lev_R.shape[0]
    while k < nlev - 1 and r <= lev_R[k + 1]:
        k += 1
    return k


@numba.njit(cache=True, inline="always")
def _cell_index(x, lo, h, n):
    i = int(math.floor((x - lo) / h))
    if i < 0:
        i = 0
    elif i >= n:
        i = n - 1
    return i


@numba.njit(cache=True)
def _insert(j, sph, grid, lo):
    """Link sphere ``j`` (already stored in ``sph``) into its level's cell list."""
    pos, rad, nxt = sph.pos, sph.rad, sph.nxt
    head, lev_off, lev_n, lev_h, lev_R, lev_cnt = grid
    k = _level_of(rad[j], lev_R)
    ix = _cell_index(pos[j, 0], lo[0], lev_h[k, 0], lev_n[k, 0])
    iy = _cell_index(pos[j, 1], lo[1], lev_h[k, 1], lev_n[k, 1])
    iz = _cell_index(pos[j, 2], lo[2], lev_h[k, 2], lev_n[k, 2])
    c = lev_off[k] + (ix * lev_n[k, 1] + iy) * lev_n[k, 2] + iz
    nxt[j] = head[c]
    head[c] = j
    lev_cnt[k] += 1


@numba.njit(cache=True)
def _build(n, sph, grid, lo):
    """(Re)build the index from the first ``n`` spheres."""
    grid.head[:] = -1
    grid.lev_cnt[:] = 0
    for j in range(n):
        _insert(j, sph, grid, lo)


@numba.njit(cache=True, inline="always")
def _cell_range(c, reach, lo, h, n, per):
    """First cell and number of cells along one axis within ``reach`` of ``c``."""
    a0 = int(math.floor((c - reach - lo) / h))
    a1 = int(math.floor((c + reach - lo) / h))
    if per:
        if a1 - a0 + 1 >= n:
            return 0, n
    else:
        if a0 < 0:
            a0 = 0
        if a1 > n - 1:
            a1 = n - 1
    return a0, a1 - a0 + 1


@numba.njit(cache=True, inline="always")
def _wrap(i, n):
    if i < 0:
        return i + n
    if i >= n:
        return i - n
    return i


@numba.njit(cache=True, inline="always")
def _image(d, L, per):
    if per:
        return d - L * math.floor(d / L + 0.5)
    return d


@numba.njit(cache=True, inline="always")
def _cell_hit(x, y, z, r, cell, sph, head, L, px, py, pz):
    """Whether a sphere in cell ``cell`` overlaps the candidate (x, y, z, r)."""
    pos, rad, nxt = sph.pos, sph.rad, sph.nxt
    j = head[cell]
    while j >= 0:
        ddx = _image(x - pos[j, 0], L[0], px)
        ddy = _image(y - pos[j, 1], L[1], py)
        ddz = _image(z - pos[j, 2], L[2], pz)
        s = r + rad[j]
        if ddx * ddx + ddy * ddy + ddz * ddz < s * s:
            return True
        j = nxt[j]
    return False


@numba.njit(cache=True)
def _overlaps(x, y, z, r, sph, grid, box):
    """Whether a sphere (x, y, z, r) overlaps (centre distance < sum of radii) any stored one.

    On each level the cells within reach are visited in shells of growing Chebyshev
    distance from the candidate's own cell, so that a rejection (the common case) is
    usually found in the first few cells even when the reach spans many of them.
    """
    head, lev_off, lev_n, lev_h, lev_R, lev_cnt = grid
    lo, L, per = box.lo, box.L, box.per
    px = per[0]
    py = per[1]
    pz = per[2]
    for k in range(lev_R.shape[0]):
        if lev_cnt[k] == 0:
            continue
        reach = r + lev_R[k]
        nx = lev_n[k, 0]
        ny = lev_n[k, 1]
        nz = lev_n[k, 2]
        x0, cx = _cell_range(x, reach, lo[0], lev_h[k, 0], nx, px)
        y0, cy = _cell_range(y, reach, lo[1], lev_h[k, 1], ny, py)
        z0, cz = _cell_range(z, reach, lo[2], lev_h[k, 2], nz, pz)
        # the candidate's own cell, clamped into the range (offsets below are from it)
        ix0 = min(max(int(math.floor((x - lo[0]) / lev_h[k, 0])), x0), x0 + cx - 1)
        iy0 = min(max(int(math.floor((y - lo[1]) / lev_h[k, 1])), y0), y0 + cy - 1)
        iz0 = min(max(int(math.floor((z - lo[2]) / lev_h[k, 2])), z0), z0 + cz - 1)
        lx, hx = x0 - ix0, x0 + cx - 1 - ix0
        ly, hy = y0 - iy0, y0 + cy - 1 - iy0
        lz, hz = z0 - iz0, z0 + cz - 1 - iz0
        shells = max(max(-lx, hx), max(max(-ly, hy), max(-lz, hz)))
        off = lev_off[k]
        for sh in range(shells + 1):
            for ox in range(max(-sh, lx), min(sh, hx) + 1):
                ix = _wrap(ix0 + ox, nx)
                edge_x = ox == sh or ox == -sh
                for oy in range(max(-sh, ly), min(sh, hy) + 1):
                    base = off + (ix * ny + _wrap(iy0 + oy, ny)) * nz
                    if edge_x or oy == sh or oy == -sh:
                        for oz in range(max(-sh, lz), min(sh, hz) + 1):
                            if _cell_hit(x, y, z, r, base + _wrap(iz0 + oz, nz), sph,
                                         head, L, px, py, pz):
                                return True
                    else:
                        if -sh >= lz:
                            if _cell_hit(x, y, z, r, base + _wrap(iz0 - sh, nz), sph,
                                         head, L, px, py, pz):
                                return True
                        if sh <= hz and sh > 0:
                            if _cell_hit(x, y, z, r, base + _wrap(iz0 + sh, nz), sph,
                                         head, L, px, py, pz):
                                return True
    return False


@numba.njit(cache=True)
def _mark(x, y, z, rj, bm, lo, per):
    """Mark the voxels that lie wholly within ``(rj + r_lo)(1 - 1e-9) - pad`` of (x, y, z).

    The margin (``1e-9`` relative, ``pad`` of a few ulps of the coordinates, absolute)
    covers the round-off of the cell arithmetic.
    """
    vox, vox_n, vox_s = bm.bits, bm.n, bm.s
    R = (rj + bm.r_lo) * (1.0 - 1e-9) - bm.pad
    if R <= 0.0:
        return
    R2 = R * R
    nx = vox_n[0]
    ny = vox_n[1]
    nz = vox_n[2]
    sx = vox_s[0]
    sy = vox_s[1]
    sz = vox_s[2]
    for ix_ in range(int(math.floor((x - R - lo[0]) / sx)), int(math.floor((x + R - lo[0]) / sx)) + 1):
        if not per[0] and (ix_ < 0 or ix_ >= nx):
            continue
        a = lo[0] + ix_ * sx              # this voxel image's extent [a, a + sx]
        fx = max(abs(x - a), abs(x - a - sx))
        fx2 = fx * fx
        if fx2 >= R2:
            continue
        ix = ix_ % nx
        for iy_ in range(int(math.floor((y - R - lo[1]) / sy)), int(math.floor((y + R - lo[1]) / sy)) + 1):
            if not per[1] and (iy_ < 0 or iy_ >= ny):
                continue
            b = lo[1] + iy_ * sy
            fy = max(abs(y - b), abs(y - b - sy))
            rest = R2 - fx2 - fy * fy
            if rest <= 0.0:
                continue
            zr = math.sqrt(rest)
            # voxels [c, c + sz] with z - zr < c and c + sz < z + zr (their far corner
            # is then within R; round-off here is covered by the margin of R)
            iz0 = int(math.floor((z - zr - lo[2]) / sz)) + 1
            iz1 = int(math.ceil((z + zr - lo[2]) / sz)) - 2
            if not per[2]:
                iz0 = max(iz0, 0)
                iz1 = min(iz1, nz - 1)
            base = (ix * ny + iy_ % ny) * nz
            for iz_ in range(iz0, iz1 + 1):
                k = base + iz_ % nz
                vox[k >> 3] |= np.uint8(1 << (k & 7))


@numba.njit(cache=True)
def _mark_all(n, sph, bm, lo, per):
    """(Re)build the bitmap from the first ``n`` spheres."""
    bm.bits[:] = 0
    pos, rad = sph.pos, sph.rad
    for j in range(n):
        _mark(pos[j, 0], pos[j, 1], pos[j, 2], rad[j], bm, lo, per)


@numba.njit(cache=True, inline="always")
def voxel_of(x, y, z, bm, lo):
    """Index of the voxel of map ``bm`` (any with voxels per axis ``n`` and sides ``s``)
    holding (x, y, z), clamped into the map."""
    vox_n, vox_s = bm.n, bm.s
    ix = _cell_index(x, lo[0], vox_s[0], vox_n[0])
    iy = _cell_index(y, lo[1], vox_s[1], vox_n[1])
    iz = _cell_index(z, lo[2], vox_s[2], vox_n[2])
    return (ix * vox_n[1] + iy) * vox_n[2] + iz


@numba.njit(cache=True, inline="always")
def _blocked(x, y, z, bm, lo):
    vox, vox_n, vox_s = bm.bits, bm.n, bm.s
    ix = _cell_index(x, lo[0], vox_s[0], vox_n[0])
    iy = _cell_index(y, lo[1], vox_s[1], vox_n[1])
    iz = _cell_index(z, lo[2], vox_s[2], vox_n[2])
    k = (ix * vox_n[1] + iy) * vox_n[2] + iz
    return (vox[k >> 3] >> (k & 7)) & 1


@numba.njit(cache=True)
def passed_fraction(bm, box, u, r, m):
    """Of the first ``m`` unit triples of ``u`` placed for radius ``r`` as the box mode of
    :func:`_rsa_run` places them, the fraction the bitmap ``bm`` passes to the cell lists
    (0 if ``r`` fits nowhere)."""
    lo, L, per, pad = box
    c = np.empty(3)
    free = 0
    for t in range(m):
        for a in range(3):
            if per[a]:
                x = lo[a] + u[t, a] * L[a]
                if x >= lo[a] + L[a]:
                    x = lo[a]
            else:
                m0 = lo[a] + r + pad[a]
                m1 = lo[a] + L[a] - r - pad[a]
                if m1 < m0:
                    return 0.0
                x = min(m0 + u[t, a] * (m1 - m0), m1)
            c[a] = x
        free += 1 - _blocked(c[0], c[1], c[2], bm, lo)
    return free / m


@numba.njit(cache=True)
def _place(x, y, z, r, state, sph, grid, box, bm):
    """Store and index an accepted sphere; reset the failure count; next radius (the level
    map's :func:`porosim_rsa._levels._place` shares the storing, :func:`_store`)."""
    if bm.on:
        _mark(x, y, z, r, bm, box.lo, box.per)
    _store(x, y, z, r, state, sph, grid, box)


@numba.njit(cache=True, inline="always")
def _store(x, y, z, r, state, sph, grid, box):
    """Store and index an accepted sphere; reset the failure count; next radius (inlined:
    a call that takes arrays costs their reference counting)."""
    st = state[0]
    n = st.n
    sph.pos[n, 0] = x
    sph.pos[n, 1] = y
    sph.pos[n, 2] = z
    sph.rad[n] = r
    _insert(n, sph, grid, box.lo)
    st.n = n + 1
    st.ri += 1
    st.fails = 0
    st.volume += FOUR_THIRDS_PI * r * r * r


@numba.njit(cache=True)
def _reject(state, redraw):
    st = state[0]
    st.fails += 1
    if redraw:
        st.ri += 1


@numba.njit(cache=True, inline="always")
def stop_code(st, lim, cap, nq, uniforms_left, r_next, r_grid, r_map):
    """Why the attempt loop must stop before its next attempt (``STOP_*``), or 0: ``st``
    the record of counters, ``cap`` spheres that fit the arrays, ``nq`` radii in the queue,
    ``r_next`` the radius at ``st.ri`` (read only if ``st.ri < nq``), ``r_grid`` the largest
    radius the index takes, ``r_map`` the map's ``r_lo`` (0 without a map). Scalars only:
    arrays handed to a helper cost reference counting in the hot loop (measured: 200 ns
    an attempt)."""
    if st.volume >= lim.target_volume:
        return STOP_TARGET
    if st.n >= lim.max_spheres:
        return STOP_SPHERES
    if st.fails >= lim.max_failures:
        return STOP_FAILURES
    if st.attempts >= lim.max_attempts:
        return STOP_ATTEMPTS
    if st.n >= cap:
        return STOP_FULL
    if st.ri >= nq:
        return STOP_NEED_RADII
    if not uniforms_left:
        return STOP_NEED_UNIFORMS
    if r_next > r_grid:
        return STOP_GROW_GRID
    if r_next < r_map:
        return STOP_VOXELS
    return 0


@numba.njit(cache=True)
def _rsa_run(state, sph, grid, box, bm, draws, lim):
    """Attempt insertions until a stop condition; the stop code goes to ``state[0].code``.

    ``draws.u`` (M, 3) holds unit-cube numbers for candidate centres, ``draws.radii`` the
    queue of radii. In ``MODE_BOX`` the domain is its bounding box: a centre is drawn
    uniformly where the sphere fits (``[lo + r + pad, hi - r - pad]`` on wall axes, with
    ``pad`` a few ulps so that rounding never puts a sphere through a wall, ``[lo, hi)`` on
    periodic ones) and accepted if it overlaps nothing. Otherwise the centres ``X`` (M, 3)
    are uniform in the bounds (``lo + u L``, computed by the caller, which also evaluated
    the domain's signed distance ``sd`` at exactly these points); a centre must fit
    between the walls and overlap nothing, and in ``MODE_SDF`` have ``sd <= -r`` (then it
    is placed), in ``MODE_ASK`` ``sd < 0``, after which the loop stops with
    ``STOP_PENDING`` so that the caller asks the domain.
    """
    st = state[0]
    lo, L, per, pad = box
    radii, u, X, sd = draws
    mode, redraw = lim.mode, lim.redraw
    lev_R = grid.lev_R
    vox_on, vox_rlo = bm.on, bm.r_lo
    cap = sph.pos.shape[0]
    nq = radii.shape[0]
    nu = u.shape[0]
    c = np.empty(3)
    while True:
        if st.volume >= lim.target_volume:
            st.code = STOP_TARGET
            return
        if st.n >= lim.max_spheres:
            st.code = STOP_SPHERES
            return
        if st.fails >= lim.max_failures:
            st.code = STOP_FAILURES
            return
        if st.attempts >= lim.max_attempts:
            st.code = STOP_ATTEMPTS
            return
        if st.n >= cap:
            st.code = STOP_FULL
            return
        if st.ri >= nq:
            st.code = STOP_NEED_RADII
            return
        if st.ui >= nu:
            st.code = STOP_NEED_UNIFORMS
            return
        r = radii[st.ri]
        if r > lev_R[0]:
            st.code = STOP_GROW_GRID
            return
        if vox_on and r < vox_rlo:
            st.code = STOP_VOXELS
            return
        t = st.ui
        st.ui = t + 1
        st.attempts += 1
        fits = True
        for a in range(3):
            if per[a]:
                if mode == MODE_BOX:
                    x = lo[a] + u[t, a] * L[a]
                    if x >= lo[a] + L[a]:
                        x = lo[a]
                else:
                    x = X[t, a]
                if 2.0 * r > L[a]:      # it would overlap its own periodic image
                    fits = False
            else:
                m0 = lo[a] + r + pad[a]          # lowest centre that fits
                m1 = lo[a] + L[a] - r - pad[a]   # highest centre that fits
                if mode == MODE_BOX:
                    if m1 < m0:
                        fits = False
                        x = lo[a]
                    else:
                        x = m0 + u[t, a] * (m1 - m0)
                        if x > m1:
                            x = m1
                else:
                    x = X[t, a]
                    if x < m0 or x > m1:
                        fits = False
            c[a] = x
        if fits and mode == MODE_SDF:
            fits = sd[t] <= -r
        elif fits and mode == MODE_ASK:
            fits = sd[t] < 0.0
        if fits and vox_on:
            fits = _blocked(c[0], c[1], c[2], bm, lo) == 0
        if not fits:
            _reject(state, redraw)
            continue
        if _overlaps(c[0], c[1], c[2], r, sph, grid, box):
            _reject(state, redraw)
            continue
        if mode == MODE_ASK:
            st.x = c[0]
            st.y = c[1]
            st.z = c[2]
            st.r = r
            st.code = STOP_PENDING
            return
        _place(c[0], c[1], c[2], r, state, sph, grid, box, bm)
