"""The exclusion map of radius levels that the skipping loop of a box uses (metres).

The bounding box is cut into small voxels, and each voxel holds a level (one byte) that
says from which candidate radius on a centre anywhere in it certainly overlaps a placed
sphere: ``t(v) = min_j (maxdist(v, c_j) - r_j)`` (with a safety margin), quantised
downwards on 254 steps between ``r_lo``, a lower bound of every radius still to come, and
``r_hi``, the largest radius expected. A candidate of radius ``r`` in voxel ``v`` is
rejected with one memory read when its own level ``level(r)`` exceeds the voxel's; level
0 blocks every radius, 255 none. The map only ever rejects candidates the cell lists would
reject too. It is finer than the bitmap of :mod:`porosim_rsa._kernels` (which blocks only
where every radius >= ``r_lo`` is excluded, level 0 here) and costs more: eight times the
memory, and a placed sphere lowers the levels of every voxel within ``r_j + r_hi`` of it,
not only within ``r_j + r_lo``. The driver builds it only when it pays
(:func:`porosim_rsa._driver.levels_pay`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from . import _kernels as K

#: Level of a voxel that blocks no radius (the map's initial value).
LEVEL_FREE = 255


class LevelMap(NamedTuple):
    """The exclusion map: ``lev`` (one uint8 level per voxel, x-major), voxels per axis
    ``n`` (3,), voxel sides ``s`` (3,) m, ``on`` (False: unused), the radius lower bound
    ``r_lo`` m it was built for, the level step ``dr`` m, the absolute safety margin
    ``pad`` m; for the skipping of :mod:`porosim_rsa._skip`: the core, voxel index ranges
    ``core`` (2, 3) [first, end) whose voxels lie wholly where a sphere of radius
    ``r_core`` m fits, and per radius class ``c`` (levels from ``cls[c]`` on) the list of
    core voxels free for it (level >= ``cls[c]``) in ``free[start[c]:start[c+1]]`` (lazily
    pruned: it may hold blocked ones), their number ``cnt[0, c]`` and the list's length
    ``cnt[1, c]``."""

    lev: np.ndarray
    n: np.ndarray
    s: np.ndarray
    on: bool
    r_lo: float
    dr: float
    pad: float
    core: np.ndarray
    r_core: float
    cls: np.ndarray
    free: np.ndarray
    start: np.ndarray
    cnt: np.ndarray


@numba.njit(cache=True, inline="always")
def radius_level(r, bm):
    """The level of a candidate radius ``r`` (>= ``r_lo``): it is blocked in a voxel whose
    level is lower. ``1 + floor((r - r_lo) / dr)``, at most ``LEVEL_FREE``."""
    q = (r - bm.r_lo) * (1.0 / bm.dr)
    if q >= LEVEL_FREE - 1:
        return LEVEL_FREE
    return 1 + int(math.floor(q))


@numba.njit(cache=True)
def _mark(x, y, z, rj, bm, lo, per, count=True):
    """Lower the levels of the voxels near sphere (x, y, z, rj) to what it blocks.

    A voxel whose farthest point (nearest periodic image) lies at ``D`` from the centre
    gets the threshold ``t = (D + pad) / (1 - 1e-9) - rj``: a candidate of radius r > t
    anywhere in it has centre distance < (rj + r)(1 - 1e-9) - pad, so it overlaps; the
    margin (``1e-9`` relative, ``pad`` of a few ulps of the coordinates, absolute) covers
    the round-off of the cell arithmetic and of the level quantisation. Only voxels with
    ``t`` below the top level are visited: ``D < (rj + r_lo + (LEVEL_FREE - 1) dr)(1 - 1e-9)
    - pad``. With ``count``, a core voxel whose level falls below a class's first level
    leaves that class's free count ``cnt[0, c]``.
    """
    lev, vox_n, vox_s, core, cnt, cls = bm.lev, bm.n, bm.s, bm.core, bm.cnt, bm.cls
    r_lo, dr, pad = bm.r_lo, bm.dr, bm.pad
    R = (rj + r_lo + (LEVEL_FREE - 1) * dr) * (1.0 - 1e-9) - pad
    if R <= 0.0:
        return
    R2 = R * R
    R0 = (rj + r_lo) * (1.0 - 1e-9) - pad
    R02 = R0 * R0 if R0 > 0.0 else 0.0
    inv = 1.0 / (1.0 - 1e-9)
    shift = pad * inv - rj - r_lo
    idr = 1.0 / dr
    nx = vox_n[0]
    ny = vox_n[1]
    nz = vox_n[2]
    sx = vox_s[0]
    sy = vox_s[1]
    sz = vox_s[2]
    isz = 1.0 / sz                  # (round-off of the bounds: covered as that of zr)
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
            fxy2 = fx2 + fy * fy
            rest = R2 - fxy2
            if rest <= 0.0:
                continue
            zr = math.sqrt(rest)
            # voxels [c, c + sz] with z - zr < c and c + sz < z + zr (their far corner
            # is then within R; round-off here is covered by the margin of R)
            iz0 = int(math.floor((z - zr - lo[2]) * isz)) + 1
            iz1 = int(math.ceil((z + zr - lo[2]) * isz)) - 2
            if not per[2]:
                iz0 = max(iz0, 0)
                iz1 = min(iz1, nz - 1)
            iy = iy_ % ny
            base = (ix * ny + iy) * nz
            dz0 = lo[2] - z
            # the voxels wholly within R0 = (rj + r_lo)(1 - 1e-9) - pad, [jz0, jz1], get
            # level 0 without a square root (t < r_lo there; the bitmap's bounds)
            jz0, jz1 = iz1 + 1, iz1
            rest0 = R02 - fxy2
            if rest0 > 0.0:
                zr0 = math.sqrt(rest0)
                jz0 = max(int(math.floor((z - zr0 - lo[2]) * isz)) + 1, iz0)
                jz1 = min(int(math.ceil((z + zr0 - lo[2]) * isz)) - 2, iz1)
                if jz1 < jz0:
                    jz0, jz1 = iz1 + 1, iz1
            row_core = (count and (core[0, 0] <= ix < core[1, 0])
                        and (core[0, 1] <= iy < core[1, 1]))
            for iz_ in range(iz0, jz0):
                q = _level_at(fxy2, dz0 + iz_ * sz, sz, inv, shift, idr)
                if q < LEVEL_FREE:
                    _lower(bm, base, K._wrap(iz_, nz), q, row_core)
            for iz_ in range(jz0, jz1 + 1):
                _lower(bm, base, K._wrap(iz_, nz), 0, row_core)
            for iz_ in range(jz1 + 1, iz1 + 1):
                q = _level_at(fxy2, dz0 + iz_ * sz, sz, inv, shift, idr)
                if q < LEVEL_FREE:
                    _lower(bm, base, K._wrap(iz_, nz), q, row_core)


@numba.njit(cache=True, inline="always")
def _level_at(fxy2, dz, sz, inv, shift, idr):
    """The level a voxel [dz, dz + sz] along z from the centre (the rest of its farthest
    distance squared ``fxy2``) gets: ``t - r_lo`` in steps, ``t = (D + pad) / (1 - 1e-9) -
    rj``; LEVEL_FREE if it blocks no radius."""
    fz = max(abs(dz), abs(dz + sz))
    tq = (math.sqrt(fxy2 + fz * fz) * inv + shift) * idr
    if tq < 0.0:
        return 0
    if tq >= LEVEL_FREE - 1:
        return LEVEL_FREE
    return 1 + int(tq)


@numba.njit(cache=True, inline="always")
def _lower(bm, base, iz, q, row_core):
    """Lower voxel ``base + iz`` to level ``q``; a core voxel (``row_core``: its row is)
    that falls below a class's first level leaves that class's free count."""
    lev, cls = bm.lev, bm.cls
    k = base + iz
    old = lev[k]
    if q < old:
        lev[k] = q
        if row_core and q < cls[-1] and bm.core[0, 2] <= iz < bm.core[1, 2]:
            for c in range(cls.shape[0]):
                if q < cls[c] <= old:
                    bm.cnt[0, c] -= 1


@numba.njit(cache=True)
def _mark_all(n, sph, bm, lo, per):
    """(Re)build the map from the first ``n`` spheres, in the order of their voxels (the
    voxels of consecutive spheres then share cache lines: measured 2x faster than in the
    order placed); the free counts are left to :func:`porosim_rsa._skip.build_free`."""
    bm.lev[:] = LEVEL_FREE
    pos, rad = sph.pos, sph.rad
    key = np.empty(n, np.int64)
    for j in range(n):
        key[j] = K.voxel_of(pos[j, 0], pos[j, 1], pos[j, 2], bm, lo)
    for j in np.argsort(key):
        _mark(pos[j, 0], pos[j, 1], pos[j, 2], rad[j], bm, lo, per, False)


@numba.njit(cache=True)
def _place(x, y, z, r, state, sph, grid, box, bm):
    """Lower the map's levels near an accepted sphere; store and index it."""
    _mark(x, y, z, r, bm, box.lo, box.per)
    K._store(x, y, z, r, state, sph, grid, box)
