"""Numba kernels of the grid-compact packer: Algorithm 1 (initial placement on a grid with
noise) and Algorithm 2 (compaction against the planes bounding the neighbours), made exact
by a cell list.

All kernels work on plain arrays.  The grid is stored as flat arrays indexed by
``idx = (k * nj + j) * ni + i`` (i = column along x, j = row along y, k = layer along z),
exactly the order in which the paper places and compacts the spheres.

Status codes written to ``status``:

* ``KEPT`` (0)      the sphere is compacted, inside the box and overlaps nothing;
* ``PRUNED`` (1)    after compaction the sphere sticks out of the box (the paper's pruning);
* ``DELETED`` (2)   the sphere overlapped an earlier sphere even at its initial position
                    (possible only across a periodic seam) and was removed.

State travels in named records (numba compiles namedtuples into structs read by field
name): :class:`Cuboid` (the box), :class:`CellList` (kept spheres in the cell-list
hierarchy), :class:`Compaction` (the parameters of Algorithm 2), and the counters of a
run, one record of the structured dtype :data:`COUNTERS`.
"""
from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

KEPT = 0
PRUNED = 1
DELETED = 2

#: error codes returned by :func:`_compact_bed`
OK = 0
ITERATION_CAP = 1

BISECTION_STEPS = 40

#: Counters of :func:`_compact_bed` (one record): compaction moves in total, spheres moved
#: back, spheres deleted, and the index of the sphere that hit the iteration cap.
COUNTERS = np.dtype([("moves", np.int64), ("moved_back", np.int64), ("deleted", np.int64),
                     ("failed", np.int64)])


def new_counters() -> np.ndarray:
    """A zeroed :data:`COUNTERS` array of one record (index it by field name)."""
    return np.zeros(1, dtype=COUNTERS)


class Cuboid(NamedTuple):
    """The box: corners ``lo``, ``hi`` (3,) m, side ``length`` = hi - lo (3,) m, and the
    periodic axes ``periodic`` (3,) bool."""

    lo: np.ndarray
    hi: np.ndarray
    length: np.ndarray
    periodic: np.ndarray


class CellList(NamedTuple):
    """Spheres ``pos`` (n, 3) m, ``radii`` (n,) m in a hierarchy of cell lists (see the
    comment above :func:`_overlaps_any`): ``head`` (cells,) and ``nxt`` (n,) the linked
    lists, per level the cell sides ``cell`` (L, 3) m, cells per axis ``ncell`` (L, 3), head
    offset ``hoff`` (L,), largest radius ``rb`` (L,) m and sphere count ``count`` (L,)."""

    pos: np.ndarray
    radii: np.ndarray
    head: np.ndarray
    nxt: np.ndarray
    cell: np.ndarray
    ncell: np.ndarray
    hoff: np.ndarray
    rb: np.ndarray
    count: np.ndarray


class Compaction(NamedTuple):
    """Parameters of Algorithm 2: stop distance ``rho`` (m), neighbours ``n_nb`` bounding a
    sphere, clearance ``margin`` (m) and the cap on moves of one sphere ``max_iter``."""

    rho: float
    n_nb: int
    margin: float
    max_iter: int


@numba.njit(cache=True)
def _initial_positions(radii, noise, ni, nj, nk, lo, margin, out):
    """Algorithm 1: place spheres row by row (x), rows layer by layer (y), layers upwards (z).

    ``noise`` (n, 3) holds the already scaled uniform disturbances ``u(0, init_noise)``.
    A new sphere's lower bound along x is the largest x reached so far in its row (or the
    wall), along y the largest y reached by the whole previous row (or the wall), along z
    the largest z reached by the whole previous layer.  ``margin`` is a tiny safety gap
    (1e-9 of the mean radius) that keeps touching spheres provably apart in floating point.
    """
    prev_z_max = lo[2]
    for k in range(nk):
        z_max = -np.inf
        prev_y_max = lo[1]
        for j in range(nj):
            y_max = -np.inf
            prev_x_max = lo[0]
            for i in range(ni):
                idx = (k * nj + j) * ni + i
                r = radii[idx]
                x = prev_x_max + r + margin + noise[idx, 0]
                y = prev_y_max + r + margin + noise[idx, 1]
                z = prev_z_max + r + margin + noise[idx, 2]
                out[idx, 0] = x
                out[idx, 1] = y
                out[idx, 2] = z
                if x + r > prev_x_max:
                    prev_x_max = x + r
                if y + r > y_max:
                    y_max = y + r
                if z + r > z_max:
                    z_max = z + r
            prev_y_max = y_max
        prev_z_max = z_max


@numba.njit(cache=True)
def _boundaries(pos, radii, i, j, k, ni, nj, n_nb, lo):
    """The three planes of Algorithm 2 for sphere (i, j, k), from already compacted spheres:
    x: the sphere before it in its row; y: row j-1 within +-n_nb columns; z: layer k-1
    within +-n_nb columns and rows.  The wall where there is no such neighbour."""
    if i == 0:
        bx = lo[0]
    else:
        q = (k * nj + j) * ni + i - 1
        bx = pos[q, 0] + radii[q]
    if j == 0:
        by = lo[1]
    else:
        by = -np.inf
        for ii in range(max(0, i - n_nb), min(ni, i + n_nb + 1)):
            q = (k * nj + j - 1) * ni + ii
            v = pos[q, 1] + radii[q]
            if v > by:
                by = v
    if k == 0:
        bz = lo[2]
    else:
        bz = -np.inf
        for jj in range(max(0, j - n_nb), min(nj, j + n_nb + 1)):
            for ii in range(max(0, i - n_nb), min(ni, i + n_nb + 1)):
                q = ((k - 1) * nj + jj) * ni + ii
                v = pos[q, 2] + radii[q]
                if v > bz:
                    bz = v
    return bx, by, bz


@numba.njit(cache=True, inline="always")
def _cell_index(v, lo, cell, n):
    c = int(np.floor((v - lo) / cell))
    if c < 0:
        c = 0
    if c >= n:
        c = n - 1
    return c


@numba.njit(cache=True, inline="always")
def _axis_range(a_lo, a_hi, lo, cell, n, periodic):
    """Cells (unwrapped indices; wrap with % n) that [a_lo, a_hi] touches along an axis."""
    c0 = int(np.floor((a_lo - lo) / cell))
    c1 = int(np.floor((a_hi - lo) / cell))
    if periodic:
        if c1 - c0 + 1 >= n:
            return 0, n - 1
        return c0, c1
    return max(0, c0), min(n - 1, c1)


# The cell list is a hierarchy of levels so that the few large spheres of a wide radius law
# do not make every cell large: level l holds the spheres with rb[l-1] < r <= rb[l] in cells
# at least 2 rb[l] wide.  ``cell`` (L, 3), ``ncell`` (L, 3), ``hoff`` (L,) (offset of each
# level's heads in ``head``), ``rb`` (L,) (largest radius of each level), ``count`` (L,)
# (spheres in each level).  A query of reach r + rb[l] visits only the cells the reach
# touches, in each non-empty level.

@numba.njit(cache=True)
def _overlaps_any(p, r, cl, box, margin):
    """True if a sphere (p, r) comes closer than ``margin`` to a sphere in the cell list
    (minimum image on periodic axes, and its own image when a periodic side is too short)."""
    pos, radii, head, nxt, cell, ncell, hoff, rb, count = cl
    lo, length, periodic = box.lo, box.length, box.periodic
    for a in range(3):
        if periodic[a] and length[a] < 2.0 * r + margin:
            return True
    px, py, pz = p[0], p[1], p[2]
    any_periodic = periodic[0] or periodic[1] or periodic[2]
    for lev in range(rb.shape[0]):
        if count[lev] == 0:
            continue
        reach = r + rb[lev] + margin
        nx, ny, nz = ncell[lev, 0], ncell[lev, 1], ncell[lev, 2]
        x0, x1 = _axis_range(px - reach, px + reach, lo[0], cell[lev, 0], nx, periodic[0])
        y0, y1 = _axis_range(py - reach, py + reach, lo[1], cell[lev, 1], ny, periodic[1])
        z0, z1 = _axis_range(pz - reach, pz + reach, lo[2], cell[lev, 2], nz, periodic[2])
        off = hoff[lev]
        for cz in range(z0, z1 + 1):
            wz = cz % nz
            for cy in range(y0, y1 + 1):
                base = off + (wz * ny + cy % ny) * nx
                for cx in range(x0, x1 + 1):
                    q = head[base + cx % nx]
                    while q >= 0:
                        dx = px - pos[q, 0]
                        dy = py - pos[q, 1]
                        dz = pz - pos[q, 2]
                        if any_periodic:
                            if periodic[0]:
                                dx -= length[0] * np.round(dx / length[0])
                            if periodic[1]:
                                dy -= length[1] * np.round(dy / length[1])
                            if periodic[2]:
                                dz -= length[2] * np.round(dz / length[2])
                        s = r + radii[q] + margin
                        if dx * dx + dy * dy + dz * dz < s * s:
                            return True
                        q = nxt[q]
    return False


@numba.njit(cache=True)
def _gather(p0, d, aa, ta, tb, r, cl, box, margin, slack, buf):
    """Blocking intervals along the segment p0 + t d (``d`` a 3-tuple, ``aa`` = |d|^2) of
    every sphere within reach of its piece t in [ta, tb], into ``buf`` rows
    [index, t1, t2, image shift x, y, z]."""
    pos, radii, head, nxt, cell, ncell, hoff, rb, count = cl
    lo, length, periodic = box.lo, box.length, box.periodic
    dx, dy, dz = d
    p1x = p0[0] + dx
    p1y = p0[1] + dy
    p1z = p0[2] + dz
    m = 0
    for lev in range(rb.shape[0]):
        if count[lev] == 0:
            continue
        reach = r + rb[lev] + margin + slack
        nx, ny, nz = ncell[lev, 0], ncell[lev, 1], ncell[lev, 2]
        a0 = p0[0] + ta * d[0]
        a1 = p0[0] + tb * d[0]
        x0, x1 = _axis_range(min(a0, a1) - reach, max(a0, a1) + reach, lo[0], cell[lev, 0],
                             nx, periodic[0])
        a0 = p0[1] + ta * d[1]
        a1 = p0[1] + tb * d[1]
        y0, y1 = _axis_range(min(a0, a1) - reach, max(a0, a1) + reach, lo[1], cell[lev, 1],
                             ny, periodic[1])
        a0 = p0[2] + ta * d[2]
        a1 = p0[2] + tb * d[2]
        z0, z1 = _axis_range(min(a0, a1) - reach, max(a0, a1) + reach, lo[2], cell[lev, 2],
                             nz, periodic[2])
        off = hoff[lev]
        for cz in range(z0, z1 + 1):
            wz = cz % nz
            for cy in range(y0, y1 + 1):
                base = off + (wz * ny + cy % ny) * nx
                for cx in range(x0, x1 + 1):
                    q = head[base + cx % nx]
                    while q >= 0:
                        # image of centre q nearest to the end of the segment
                        sx = 0.0
                        sy = 0.0
                        sz = 0.0
                        ex = p1x - pos[q, 0]
                        ey = p1y - pos[q, 1]
                        ez = p1z - pos[q, 2]
                        if periodic[0]:
                            sx = length[0] * np.round(ex / length[0])
                        if periodic[1]:
                            sy = length[1] * np.round(ey / length[1])
                        if periodic[2]:
                            sz = length[2] * np.round(ez / length[2])
                        wx = ex - sx - dx
                        wy = ey - sy - dy
                        wz_ = ez - sz - dz
                        bb = 2.0 * (dx * wx + dy * wy + dz * wz_)
                        sr = r + radii[q] + margin
                        cc = wx * wx + wy * wy + wz_ * wz_ - sr * sr
                        disc = bb * bb - 4.0 * aa * cc
                        t1 = 2.0
                        t2 = 2.0
                        if disc > 0.0:
                            sq = np.sqrt(disc)
                            t1 = (-bb - sq) / (2.0 * aa)
                            t2 = (-bb + sq) / (2.0 * aa)
                        if m == buf.shape[0]:
                            grown = np.empty((2 * buf.shape[0], 6))
                            grown[:m] = buf[:m]
                            buf = grown
                        buf[m, 0] = q
                        buf[m, 1] = t1
                        buf[m, 2] = t2
                        buf[m, 3] = sx
                        buf[m, 4] = sy
                        buf[m, 5] = sz
                        m += 1
                        q = nxt[q]
    return m, buf


@numba.njit(cache=True)
def _last_free_t(p0, p1, r, cl, box, margin, buf):
    """Largest t in [0, 1] such that p0 + t (p1 - p0) keeps ``margin`` from every sphere
    in the cell list, solving one quadratic per neighbour of the segment (each neighbour
    blocks the open interval between the two roots).  The segment is searched backwards
    from t = 1 in pieces about one cell long, gathering only the neighbours of the piece,
    so that a short back-off stays cheap.  The caller guarantees that t = 0 is free.
    Returns ``(t, ok, buf)``: ``ok`` says that the point at t passed a direct distance
    check against every neighbour gathered (False only if rounding defeated the roots;
    the caller then bisects).  ``buf`` is a scratch array, grown when needed."""
    pos, radii, cell = cl.pos, cl.radii, cl.cell
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    aa = dx * dx + dy * dy + dz * dz
    if aa == 0.0:
        return 0.0, True, buf
    seg = np.sqrt(aa)
    h = min(cell[0, 0], min(cell[0, 1], cell[0, 2]))
    step = min(1.0, h / seg)
    slack = 1e-6 * seg
    top = 1.0
    m = 0
    t = 1.0
    while True:
        bottom = max(0.0, top - step)
        m, buf = _gather(p0, (dx, dy, dz), aa, bottom, top, r, cl, box, margin, slack, buf)
        t = top
        changed = True
        while changed:
            changed = False
            for u in range(m):
                if buf[u, 1] < t and t <= buf[u, 2] and buf[u, 2] > 0.0:
                    t = buf[u, 1]
                    changed = True
        if t >= bottom or bottom <= 0.0:
            break
        top = t
    t -= 1e-9
    if t < 0.0:
        t = 0.0
    # direct check of the point at t against every neighbour gathered for its piece
    px = p0[0] + t * dx
    py = p0[1] + t * dy
    pz = p0[2] + t * dz
    for u in range(m):
        q = int(buf[u, 0])
        ex = px - (pos[q, 0] + buf[u, 3])
        ey = py - (pos[q, 1] + buf[u, 4])
        ez = pz - (pos[q, 2] + buf[u, 5])
        sr = r + radii[q] + margin
        if ex * ex + ey * ey + ez * ez < sr * sr:
            return t, False, buf
    return t, True, buf


@numba.njit(cache=True)
def _inside_box(p, r, lo, hi, periodic):
    for a in range(3):
        if periodic[a]:
            if p[a] < lo[a] or p[a] >= hi[a]:
                return False
        else:
            if p[a] - r < lo[a] or p[a] + r > hi[a]:
                return False
    return True


@numba.njit(cache=True)
def _compact_bed(radii, init, shape, box, opts, levels, pos, status, counters):
    """Algorithm 2 plus pruning plus the exact no-overlap guarantee.

    For each sphere in grid order: the distances dx, dy, dz of its surface to the three
    planes of :func:`_boundaries` (plus ``margin``); while the largest is >= rho, move the
    sphere by a third of it along that axis (towards lower coordinates).  More than
    ``max_iter`` moves for one sphere stops with ``ITERATION_CAP`` (``failed`` of
    ``counters`` holds the sphere's index).  The planes only see a neighbourhood, so the result is then
    checked against every earlier kept sphere with a cell list; on an overlap the sphere
    is moved back along the segment towards its initial position (to the last free point,
    found exactly from one quadratic per neighbour, bisection as a fallback; the initial
    position cannot overlap an earlier compacted sphere, because compaction only lowers
    coordinates).  A sphere that sticks out of the box is pruned at once.

    ``shape`` (ni, nj, nk) is the grid, ``box`` a :class:`Cuboid`, ``opts`` a
    :class:`Compaction`, ``levels`` (cell, ncell, rb) the cell-list hierarchy of
    :func:`cell_grid`; ``pos`` (n, 3) and ``status`` (n,) are written, and ``counters`` is a
    :data:`COUNTERS` array. Returns OK or ITERATION_CAP.
    """
    ni, nj, nk = shape
    lo, hi, periodic = box.lo, box.hi, box.periodic
    rho, n_nb, margin, max_iter = opts
    cell, ncell, rb = levels
    ctr = counters[0]
    n = ni * nj * nk
    nlev = rb.shape[0]
    hoff = np.zeros(nlev, np.int64)
    total = 0
    for lev in range(nlev):
        hoff[lev] = total
        total += ncell[lev, 0] * ncell[lev, 1] * ncell[lev, 2]
    head = np.full(total, -1, np.int64)
    count = np.zeros(nlev, np.int64)
    nxt = np.full(n, -1, np.int64)
    cl = CellList(pos, radii, head, nxt, cell, ncell, hoff, rb, count)
    any_periodic = periodic[0] or periodic[1] or periodic[2]
    p = np.empty(3)
    q = np.empty(3)
    buf = np.empty((256, 6))
    p0 = np.empty(3)
    for k in range(nk):
        for j in range(nj):
            for i in range(ni):
                idx = (k * nj + j) * ni + i
                r = radii[idx]
                bx, by, bz = _boundaries(pos, radii, i, j, k, ni, nj, n_nb, lo)
                bx += margin
                by += margin
                bz += margin
                for a in range(3):
                    p0[a] = init[idx, a]
                    p[a] = p0[a]
                dx = p[0] - r - bx
                dy = p[1] - r - by
                dz = p[2] - r - bz
                it = 0
                while max(dx, max(dy, dz)) >= rho:
                    if dx >= dy and dx >= dz:
                        p[0] -= dx / 3.0
                        dx = p[0] - r - bx
                    elif dy >= dz:
                        p[1] -= dy / 3.0
                        dy = p[1] - r - by
                    else:
                        p[2] -= dz / 3.0
                        dz = p[2] - r - bz
                    it += 1
                    if it > max_iter:
                        ctr.failed = idx
                        return ITERATION_CAP
                ctr.moves += it
                if not _inside_box(p, r, lo, hi, periodic):
                    status[idx] = PRUNED
                elif _overlaps_any(p, r, cl, box, margin):
                    # p0 cannot overlap an earlier compacted sphere (compaction only lowers
                    # coordinates); across a periodic seam it can
                    if any_periodic and _overlaps_any(p0, r, cl, box, margin):
                        status[idx] = DELETED
                        ctr.deleted += 1
                    else:
                        t_lo, ok, buf = _last_free_t(p0, p, r, cl, box, margin, buf)
                        t_hi = t_lo
                        if ok and any_periodic:
                            # the roots used the image nearest to the compacted point; on a
                            # short periodic side another image may be nearer along the
                            # segment: check the result with the minimum image
                            for a in range(3):
                                q[a] = p0[a] + t_lo * (p[a] - p0[a])
                            ok = not _overlaps_any(q, r, cl, box, margin)
                        if not ok:
                            # rounding defeated the exact solution: fall back to bisection
                            t_lo = 0.0
                            t_hi = 1.0
                        for _ in range(BISECTION_STEPS if t_hi > t_lo else 0):
                            t = 0.5 * (t_lo + t_hi)
                            for a in range(3):
                                q[a] = p0[a] + t * (p[a] - p0[a])
                            if _overlaps_any(q, r, cl, box, margin):
                                t_hi = t
                            else:
                                t_lo = t
                        for a in range(3):
                            p[a] = p0[a] + t_lo * (p[a] - p0[a])
                        ctr.moved_back += 1
                        if _inside_box(p, r, lo, hi, periodic):
                            status[idx] = KEPT
                        else:
                            status[idx] = PRUNED
                else:
                    status[idx] = KEPT
                for a in range(3):
                    pos[idx, a] = p[a]
                if status[idx] == DELETED:
                    # the plane of a deleted sphere stays at its initial position, which
                    # every later sphere was placed beyond
                    for a in range(3):
                        pos[idx, a] = p0[a]
                if status[idx] == KEPT:
                    lev = 0
                    while lev < nlev - 1 and r > rb[lev]:
                        lev += 1
                    cid = hoff[lev] + ((_cell_index(p[2], lo[2], cell[lev, 2], ncell[lev, 2])
                                        * ncell[lev, 1]
                                        + _cell_index(p[1], lo[1], cell[lev, 1], ncell[lev, 1]))
                                       * ncell[lev, 0]
                                       + _cell_index(p[0], lo[0], cell[lev, 0], ncell[lev, 0]))
                    nxt[idx] = head[cid]
                    head[cid] = idx
                    count[lev] += 1
    return OK


def cell_grid(lo, hi, radii, margin, n_max_cells=1 << 24, r_split=None, max_levels=12):
    """The cell-list hierarchy for ``radii``: ``(cell (L, 3), ncell (L, 3), rb (L,))``.

    One level (cells at least ``2 r_max`` wide) when the largest radius is at most 1.5
    times the median ``r_split``; otherwise levels of largest radius
    ``r_split * 2**l`` (the last ``r_max``), each in cells at least twice that wide.
    ``r_split`` can be forced (tests).
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    radii = np.asarray(radii, float)
    r_max = float(radii.max()) if len(radii) else 0.0
    if r_split is None:
        r_split = float(np.quantile(radii, 0.5)) if len(radii) else 0.0
        if r_max <= 1.5 * r_split:
            r_split = r_max
    r_split = min(float(r_split), r_max)
    bounds = [r_split]
    while bounds[-1] < r_max and len(bounds) < max_levels - 1:
        bounds.append(min(2.0 * bounds[-1], r_max))
    if bounds[-1] < r_max:
        bounds.append(r_max)
    length = hi - lo
    nlev = len(bounds)
    cell = np.empty((nlev, 3))
    ncell = np.empty((nlev, 3), np.int64)
    for lev, rb in enumerate(bounds):
        h = max(2.0 * rb + 2.0 * margin, 1e-300)
        n = np.maximum(1, np.floor(length / h)).astype(np.int64)
        while int(np.prod(n)) > n_max_cells:
            n = np.maximum(1, n // 2)
        ncell[lev] = n
        cell[lev] = length / n
    return cell, ncell, np.array(bounds)
