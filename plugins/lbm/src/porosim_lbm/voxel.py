"""Voxelise spheres (the core's :func:`porosim.image.voxelise`) and measure where their
surfaces cut lattice links.

Grid convention (lattice units): cell ``(i, j, k)`` along (x, y, z) has its centre at
``(i + 1/2, j + 1/2, k + 1/2)``; arrays are indexed ``[k, j, i]`` (z slowest).  A cell is
solid when its centre lies strictly inside some sphere.  On a periodic axis a sphere that
crosses the boundary also fills the cells of its periodic image.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from porosim.image import cell_span, voxelise, wrap_index  # noqa: F401  (the core's voxel grid)

from .lattice import C


@numba.njit(cache=True, error_model="numpy")
def _link_fractions(centres, radii, nzg, z0, periodic, fluid, keys, npad, sy, sz, cvec, qw):
    """For each link key (q * npad + padded index of the solid cell pulled from) found in
    the sorted ``keys``, the fraction of the link from the fluid cell to the first sphere
    surface it crosses; ``qw`` must come in filled with a value > 1 (then left for links
    that no sphere cuts, such as walls).  ``fluid`` holds the planes ``z0 : z0 + nzl`` of a
    lattice of ``nzg`` planes (an MPI slab; the whole lattice: z0 = 0, nzg = nzl)."""
    nzl, ny, nx = fluid.shape
    for s in range(radii.size):
        cx, cy, cz = centres[s, 0], centres[s, 1], centres[s, 2]
        r = radii[s]
        r2 = r * r
        (x0, x1), (y0, y1), (zz0, zz1) = cell_span(cx, r), cell_span(cy, r), cell_span(cz, r)
        for k in range(zz0, zz1 + 1):
            for j in range(y0, y1 + 1):
                for i in range(x0, x1 + 1):
                    dx = i + 0.5 - cx
                    dy = j + 0.5 - cy
                    dz = k + 0.5 - cz
                    if dx * dx + dy * dy + dz * dz >= r2:
                        continue
                    for q in range(1, 19):
                        # fluid neighbour n = s + c_q pulls direction q from s
                        a = i + cvec[q, 0]
                        b = j + cvec[q, 1]
                        c = k + cvec[q, 2]
                        aw = wrap_index(a, nx, periodic[0])
                        bw = wrap_index(b, ny, periodic[1])
                        cw = wrap_index(c, nzg, periodic[2])
                        if aw < 0 or bw < 0 or cw < 0:
                            continue
                        cw -= z0
                        if cw < 0 or cw >= nzl:
                            continue
                        if not fluid[cw, bw, aw]:
                            continue
                        # ray from n's centre towards s: p + t d, d = -c_q, t in (0, 1]
                        px = a + 0.5 - cx
                        py = b + 0.5 - cy
                        pz = c + 0.5 - cz
                        ddx = -cvec[q, 0]
                        ddy = -cvec[q, 1]
                        ddz = -cvec[q, 2]
                        aa = ddx * ddx + ddy * ddy + ddz * ddz
                        bb = px * ddx + py * ddy + pz * ddz
                        cc = px * px + py * py + pz * pz - r2
                        disc = bb * bb - aa * cc
                        if disc < 0.0:
                            disc = 0.0
                        t = (-bb - math.sqrt(disc)) / aa
                        if t < 0.0:
                            t = 0.0
                        if t > 1.0:
                            t = 1.0
                        npadded = (cw + 1) * sz + (bw + 1) * sy + aw + 1
                        key = q * npad + npadded - (cvec[q, 0] + cvec[q, 1] * sy + cvec[q, 2] * sz)
                        m = np.searchsorted(keys, key)
                        if m < keys.size and keys[m] == key and t < qw[m]:
                            qw[m] = t
    return qw


def link_fractions(centres, radii, fluid, periodic, keys, npad, *, z0=0, nz=None):
    """Wall fractions for the sorted link ``keys`` (see :func:`_link_fractions`); links no
    sphere cuts (walls at domain faces) get 1/2, the half-way position.  ``fluid`` is the
    planes ``z0:`` of a lattice of ``nz`` planes (None: all of them)."""
    nzl, ny, nx = fluid.shape
    sy = nx + 2
    sz = (ny + 2) * sy
    qw = np.full(keys.size, 2.0)
    qw = _link_fractions(np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3),
                         np.ascontiguousarray(radii, dtype=np.float64).ravel(),
                         nzl if nz is None else int(nz), int(z0),
                         np.array(periodic, dtype=np.bool_), fluid, keys, npad, sy, sz, C, qw)
    qw[qw > 1.0] = 0.5
    return qw
