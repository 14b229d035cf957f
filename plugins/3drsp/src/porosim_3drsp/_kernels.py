"""Numba kernels of the placement engine: a cell list and the placement attempt.

All arrays are plain numpy; the engine (``_driver.py``) owns them and hands them over in
named records (namedtuples, which numba compiles into structs read by field name):
:class:`Spheres` (the spheres and their cell list), :class:`Region` (walls, obstacles,
centre planes and the required rows), :class:`Tolerances`, :class:`Local` (neighbour
buffers), :class:`Front` (the front, bucketed by cap) and :class:`Draws` (uniforms and
counters). Lengths in metres. :func:`_grow` runs a whole fill stage in one call (records
:class:`Stage`, :class:`Rules`, :class:`Radii`; see the comment above it).

Geometry handed to :func:`_attempt` (fields of :class:`Region`):

* ``walls`` (nw, 4): unit inward normal n and offset d; a sphere is inside when
  ``n . x - d >= r``. A wall is a parent (tangency row ``n . x = d + r + margin``).
* ``obst`` (no, 4): excluded balls (centre, radius R); a sphere is outside when
  ``|x - c| >= R + r``; as a parent the row is ``|x - c| = R + margin + r``.
* ``cplanes`` (nc, 4): planes ``n . x = d`` on which a centre may be required to lie.
* ``req`` (2, 2) int: up to ``nreq`` required rows as (kind, index) with kind 1 = wall,
  2 = obstacle, 3 = centre plane. With ``nreq = 0`` the new sphere touches the front
  sphere and two parents, with ``nreq = 1`` the front sphere, one parent and the required
  row, with ``nreq = 2`` the front sphere and both required rows.

How the kernels are compiled (compile time and speed measured, ``docs/plugins/3drsp.md``):
the kernels called from Python (``*_call``) borrow their records' arrays (:mod:`._borrow`);
:func:`_attempt` and :func:`_place` are compiled once each, without numba's runtime
(``_nrt=False``: no reference counting, no allocation); the small helpers
(``forceinline=True, _nrt=False``) are compiled once each and inlined by LLVM into their
callers. numba's own inlining (``inline="always"``) copies a helper's IR into every caller,
which then types and lowers it again: with ``_attempt`` inlined at its five call sites that
had taken the warm-up's compile time from about 20 s to 108 s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ._borrow import borrow
from ._triplets import _cut, _reduce, _too_far


class Spheres(NamedTuple):
    """Spheres ``pos`` (cap, 3) m and ``rad`` (cap,) m in a cell list ``cells`` (cells, k)
    with ``ccount`` (cells,) members each, over the box ``lo`` (3,) m, ``L`` (3,) m with
    cell sides ``csize`` (3,) m, cells per axis ``gdim`` (3,), periodic axes ``per`` (3,);
    ``rmax`` the largest radius stored (m)."""

    pos: np.ndarray
    rad: np.ndarray
    cells: np.ndarray
    ccount: np.ndarray
    lo: np.ndarray
    L: np.ndarray
    csize: np.ndarray
    gdim: np.ndarray
    per: np.ndarray
    rmax: float


class Region(NamedTuple):
    """Walls, obstacles and centre planes (see the module docstring) and up to two required
    rows ``req`` (2, 2) as (kind, index), ``nreq`` of them in use."""

    walls: np.ndarray
    obst: np.ndarray
    cplanes: np.ndarray
    req: np.ndarray
    nreq: int


class Tolerances(NamedTuple):
    """Parent distance ``delta``, wall/obstacle ``margin``, allowed overlap ``ovl`` and the
    tangency residual tolerance ``atol`` (all m)."""

    delta: float
    margin: float
    ovl: float
    atol: float


class Work(NamedTuple):
    """Scratch arrays of one attempt, allocated once with the neighbour buffers (an
    allocation per attempt cost about a sixth of it): per local sphere the sort key
    ``key`` (m,) (surface distance to the front sphere) and surface ``gap`` (m,), the
    parent list ``order`` (m,); per constraint row
    (the front sphere, the parents, the required rows) the tables of ``_triplets``:
    ``rows`` (m + PARENT_EXTRA, 5), ``planes`` (m + PARENT_EXTRA, 4) and ``state``
    (m + PARENT_EXTRA,) (0 not reduced yet, 1 reduced, 2 no solution); tangency solutions
    ``sol`` (2, 3), a centre ``x`` (3,); per axis the cells an attempt visits (see
    :func:`_axis_cells`): ``acell`` (3, m), ``ashift`` (3, m), ``agap`` (3, m), and
    whether a cell along a required plane's normal is near the plane, ``awin`` (m,) (see
    :func:`_gather_near`)."""

    key: np.ndarray
    gap: np.ndarray
    order: np.ndarray
    rows: np.ndarray
    planes: np.ndarray
    state: np.ndarray
    sol: np.ndarray
    x: np.ndarray
    acell: np.ndarray
    ashift: np.ndarray
    agap: np.ndarray
    awin: np.ndarray


class Local(NamedTuple):
    """Neighbour buffers: centres ``lpos`` (m, 3), radii ``lrad`` (m,), indices ``lidx`` (m,),
    and the attempt's scratch arrays ``work`` (:class:`Work`)."""

    lpos: np.ndarray
    lrad: np.ndarray
    lidx: np.ndarray
    work: Work


#: rows beyond the local spheres (the front sphere, walls, obstacles, required rows) that
#: the scratch tables hold
PARENT_EXTRA = 64


def make_local(m: int) -> Local:
    """Neighbour buffers for ``m`` spheres and their scratch arrays."""
    return Local(np.empty((m, 3)), np.empty(m), np.empty(m, np.int64), _work(m, m + PARENT_EXTRA))


def _work(m, nrows):
    return Work(np.empty(m), np.empty(m), np.empty(m, np.int64), np.empty((nrows, 5)),
                np.empty((nrows, 4)),
                np.empty(nrows, np.int8), np.empty((2, 3)), np.empty(3),
                np.empty((3, m), np.int64), np.empty((3, m)), np.empty((3, m)),
                np.empty(m, np.bool_))


class Front(NamedTuple):
    """The front bucketed by cap (see :func:`_bucket`): bucket ``edges`` (m), per sphere its
    ``cap`` (m) and place ``where_b, where_k`` in ``members`` (buckets, m) with ``counts``
    (buckets,); radii below ``r_low`` (m) lower no cap. Only ``members[b, :counts[b]]`` is
    ever read, so ``members`` is allocated uninitialised."""

    edges: np.ndarray
    cap: np.ndarray
    members: np.ndarray
    counts: np.ndarray
    where_b: np.ndarray
    where_k: np.ndarray
    r_low: float


class Draws(NamedTuple):
    """Uniforms ``us`` with the next one to use ``ui[0]``, and the attempt counter ``nat``
    (1,). A fill stage's ``ui`` (3,) also holds how many of ``us`` are drawn yet,
    ``ui[1]``, and how many its next search needs, ``ui[2]`` (see ``MORE_UNIFORMS``)."""

    us: np.ndarray
    ui: np.ndarray
    nat: np.ndarray


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _cell_of(x, lo, csize, gdim, per):
    c = 0
    for a in range(3):
        k = int(np.floor((x[a] - lo[a]) / csize[a]))
        if per[a]:
            k = k % gdim[a]
        else:
            if k < 0:
                k = 0
            elif k >= gdim[a]:
                k = gdim[a] - 1
        c = c * gdim[a] + k
    return c


@numba.njit(cache=True)
def _insert(cells, ccount, j, x, lo, csize, gdim, per):
    """Put sphere j (centre x) in its cell; False if the cell is full."""
    c = _cell_of(x, lo, csize, gdim, per)
    k = ccount[c]
    if k >= cells.shape[1]:
        return False
    cells[c, k] = j
    ccount[c] = k + 1
    return True


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _base_cell(x, lo, csize, gdim, per, a):
    """Cell of x along axis a (clamped on a walled axis)."""
    b = int(np.floor((x[a] - lo[a]) / csize[a]))
    if not per[a]:
        b = min(max(b, 0), gdim[a] - 1)
    return b


@numba.njit(cache=True)
def _gather(x, reach, skip, sph, loc):
    """Spheres (all periodic images) whose centre is within ``reach`` of x, into ``loc``.

    Sphere ``skip`` is left out (its zero-shift image only). Returns the count, or -1
    when the buffers are too small.
    """
    pos, rad, cells, ccount, lo, L, csize, gdim, per = sph[:9]
    lpos, lrad, lidx = loc.lpos, loc.lrad, loc.lidx
    base0 = _base_cell(x, lo, csize, gdim, per, 0)
    base1 = _base_cell(x, lo, csize, gdim, per, 1)
    base2 = _base_cell(x, lo, csize, gdim, per, 2)
    kk0 = int(np.ceil(reach / csize[0]))
    kk1 = int(np.ceil(reach / csize[1]))
    kk2 = int(np.ceil(reach / csize[2]))
    m = 0
    cap = lpos.shape[0]
    r2 = reach * reach
    for o0 in range(-kk0, kk0 + 1):
        c0 = base0 + o0
        s0 = 0.0
        if per[0]:
            q = c0 // gdim[0]
            s0 = q * L[0]
            c0 -= q * gdim[0]
        elif c0 < 0 or c0 >= gdim[0]:
            continue
        for o1 in range(-kk1, kk1 + 1):
            c1 = base1 + o1
            s1 = 0.0
            if per[1]:
                q = c1 // gdim[1]
                s1 = q * L[1]
                c1 -= q * gdim[1]
            elif c1 < 0 or c1 >= gdim[1]:
                continue
            for o2 in range(-kk2, kk2 + 1):
                c2 = base2 + o2
                s2 = 0.0
                if per[2]:
                    q = c2 // gdim[2]
                    s2 = q * L[2]
                    c2 -= q * gdim[2]
                elif c2 < 0 or c2 >= gdim[2]:
                    continue
                c = (c0 * gdim[1] + c1) * gdim[2] + c2
                for t in range(ccount[c]):
                    j = cells[c, t]
                    if j == skip and s0 == 0.0 and s1 == 0.0 and s2 == 0.0:
                        continue
                    p0 = pos[j, 0] + s0
                    p1 = pos[j, 1] + s1
                    p2 = pos[j, 2] + s2
                    d0 = p0 - x[0]
                    d1 = p1 - x[1]
                    d2 = p2 - x[2]
                    if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                        if m >= cap:
                            return -1
                        lpos[m, 0] = p0
                        lpos[m, 1] = p1
                        lpos[m, 2] = p2
                        lrad[m] = rad[j]
                        lidx[m] = j
                        m += 1
    return m


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _row(kind, idx, r, loc, reg, margin, rows, k):
    """Fill constraint row ``rows[k]`` (see ``tangency``) for a new sphere of radius r
    touching local sphere (kind 0), wall (1) or obstacle (2) ``idx``, or centred on
    centre plane (3) ``idx``."""
    if kind == 0:
        rows[k, 0] = 0.0
        rows[k, 1] = loc.lpos[idx, 0]
        rows[k, 2] = loc.lpos[idx, 1]
        rows[k, 3] = loc.lpos[idx, 2]
        rows[k, 4] = loc.lrad[idx] + r
    elif kind == 1:
        rows[k, 0] = 1.0
        rows[k, 1] = reg.walls[idx, 0]
        rows[k, 2] = reg.walls[idx, 1]
        rows[k, 3] = reg.walls[idx, 2]
        rows[k, 4] = reg.walls[idx, 3] + r + margin
    elif kind == 2:
        rows[k, 0] = 0.0
        rows[k, 1] = reg.obst[idx, 0]
        rows[k, 2] = reg.obst[idx, 1]
        rows[k, 3] = reg.obst[idx, 2]
        rows[k, 4] = reg.obst[idx, 3] + margin + r
    else:
        rows[k, 0] = 1.0
        rows[k, 1] = reg.cplanes[idx, 0]
        rows[k, 2] = reg.cplanes[idx, 1]
        rows[k, 3] = reg.cplanes[idx, 2]
        rows[k, 4] = reg.cplanes[idx, 3]


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _free(x, r, lpos, lrad, nloc, walls, obst, ovl):
    """Whether a sphere (x, r) overlaps none of the ``nloc`` local spheres (``lpos``,
    ``lrad``) and lies inside the walls and outside the obstacles (tested first)."""
    for w in range(walls.shape[0]):
        if walls[w, 0] * x[0] + walls[w, 1] * x[1] + walls[w, 2] * x[2] - walls[w, 3] - r < 0.0:
            return False
    for o in range(obst.shape[0]):
        d0 = x[0] - obst[o, 0]
        d1 = x[1] - obst[o, 1]
        d2 = x[2] - obst[o, 2]
        if np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - obst[o, 3] - r < 0.0:
            return False
    for m in range(nloc):
        d0 = x[0] - lpos[m, 0]
        d1 = x[1] - lpos[m, 1]
        d2 = x[2] - lpos[m, 2]
        s = r + lrad[m] - ovl
        if d0 * d0 + d1 * d1 + d2 * d2 < s * s:
            return False
    return True


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _own_image(r, per, L, ovl):
    """Whether a sphere of radius r overlaps its own periodic image (its diameter exceeds a
    period ``L`` on a periodic axis ``per`` by more than ``ovl``): it fits nowhere there."""
    for a in range(3):
        if per[a] and L[a] < 2.0 * r - ovl:
            return True
    return False


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _axis_cells(x, reach, lo, L, cs, g, per, cell, shift, gap2):
    """The cells along one axis within ``reach`` of coordinate x: their index ``cell``
    (wrapped on a periodic axis), the image ``shift`` (m) and the squared distance
    ``gap2`` from x to the cell (less a millionth of a cell for round-off; inf for cells
    beyond a wall). Returns their number, or -1 when the tables are too small."""
    b = int(np.floor((x - lo) / cs))
    if not per:
        b = min(max(b, 0), g - 1)
    kk = int(np.ceil(reach / cs))
    n = 2 * kk + 1
    if n > cell.shape[0]:
        return -1
    for t in range(n):
        c = b - kk + t
        a = lo + c * cs
        e = 0.0
        if x < a:
            e = a - x
        elif x > a + cs:
            e = x - (a + cs)
        e -= 1e-6 * cs
        s = 0.0
        if per:
            q = c // g
            s = q * L
            c -= q * g
        elif c < 0 or c >= g:
            gap2[t] = np.inf
            cell[t] = 0
            shift[t] = 0.0
            continue
        else:
            if c == 0 and x < a:       # spheres clamped into the first or last cell
                e = 0.0
            if c == g - 1 and x > a + cs:
                e = 0.0
        gap2[t] = e * e if e > 0.0 else 0.0
        cell[t] = c
        shift[t] = s
    return n


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _gather_near(xi, ri, r, skip, sph, loc, tol, plane):
    """The local spheres of an attempt: those (all periodic images) that can block a centre
    touching sphere ``skip`` (centre xi, radius ri) for a new sphere of radius r -- centre
    within ``ri + 2 r + r_j + ovl`` of xi -- or be its parents, into ``loc`` in cell order
    (sphere ``skip``'s zero-shift image left out), with ``work.key[m] = |x_j - xi| - r_j``
    and ``work.gap[m] = |x_j - xi| - ri - r_j``. Cells farther than ``ri + 2 r + rmax +
    ovl`` are skipped.

    ``plane`` (n0, n1, n2, h, on): when ``on`` > 0 every candidate centre lies within
    ``atol`` of the plane ``n . x = h`` (a required wall's or centre plane's row), so a
    sphere farther than ``r + r_j + 4 atol`` from it blocks none: it is gathered only if it
    is a parent (surface gap at most ``delta`` and ``2 r + atol``), and on an axis-aligned
    plane whole slabs of cells beyond that distance are skipped unless within a parent's
    reach. The parents are those of the unrestricted gather, so the attempt is the same.
    Returns the count, or -1 when the buffers are too small."""
    pos, rad, cells, ccount, lo, L, csize, gdim, per = sph[:9]
    lpos, lrad, lidx, wk = loc
    key, gap, acell, ashift, agap, awin = wk.key, wk.gap, wk.acell, wk.ashift, wk.agap, wk.awin
    ovl, atol, delta = tol.ovl, tol.atol, tol.delta
    reach = ri + 2.0 * r + sph.rmax + ovl
    r2 = reach * reach
    n0 = _axis_cells(xi[0], reach, lo[0], L[0], csize[0], gdim[0], per[0], acell[0], ashift[0], agap[0])
    n1 = _axis_cells(xi[1], reach, lo[1], L[1], csize[1], gdim[1], per[1], acell[1], ashift[1], agap[1])
    n2 = _axis_cells(xi[2], reach, lo[2], L[2], csize[2], gdim[2], per[2], acell[2], ashift[2], agap[2])
    if n0 < 0 or n1 < 0 or n2 < 0:
        return -1
    pn0, pn1, pn2, ph, on = plane
    slab = on > 0.0
    plim = min(delta, 2.0 * r + atol)          # a parent's surface gap at most
    # the window axis: the plane's normal when it is an axis
    wa = -1
    if slab:
        if abs(pn0) == 1.0:
            wa = 0
        elif abs(pn1) == 1.0:
            wa = 1
        elif abs(pn2) == 1.0:
            wa = 2
    nw = n0 if wa == 0 else (n1 if wa == 1 else n2)
    for t in range(nw):
        awin[t] = True
    rp2 = 0.0
    if wa >= 0:
        sg = pn0 + pn1 + pn2                   # the normal's sign along the axis
        w = r + sph.rmax + 4.0 * atol + ovl
        wlo = sg * ph - w                      # blockers' coordinates along the axis
        whi = sg * ph + w
        x, lo_a, cs, g = xi[wa], lo[wa], csize[wa], gdim[wa]
        b = int(np.floor((x - lo_a) / cs))
        if not per[wa]:
            b = min(max(b, 0), g - 1)
        kk = int(np.ceil(reach / cs))
        for t in range(nw):
            c = b - kk + t
            a = lo_a + c * cs
            top = a + cs
            if not per[wa]:                    # spheres clamped into the end cells
                if c <= 0:
                    a = -np.inf
                if c >= g - 1:
                    top = np.inf
            awin[t] = a <= whi + 1e-6 * cs and top >= wlo - 1e-6 * cs
        rp = ri + sph.rmax + plim + ovl
        rp2 = rp * rp
    m = 0
    cap = lpos.shape[0]
    two_r = ri + 2.0 * r
    g1, g2 = gdim[1], gdim[2]
    for t0 in range(n0):
        e0 = agap[0, t0]
        if e0 > r2:
            continue
        s0 = ashift[0, t0]
        c0 = acell[0, t0]
        for t1 in range(n1):
            e01 = e0 + agap[1, t1]
            if e01 > r2:
                continue
            s1 = ashift[1, t1]
            c01 = (c0 * g1 + acell[1, t1]) * g2
            for t2 in range(n2):
                e = e01 + agap[2, t2]
                if e > r2:
                    continue
                if wa >= 0 and e > rp2 and not awin[t0 if wa == 0 else (t1 if wa == 1 else t2)]:
                    continue
                s2 = ashift[2, t2]
                c = c01 + acell[2, t2]
                for t in range(ccount[c]):
                    j = cells[c, t]
                    if j == skip and s0 == 0.0 and s1 == 0.0 and s2 == 0.0:
                        continue
                    p0 = pos[j, 0] + s0
                    p1 = pos[j, 1] + s1
                    p2 = pos[j, 2] + s2
                    d0 = p0 - xi[0]
                    d1 = p1 - xi[1]
                    d2 = p2 - xi[2]
                    dd = d0 * d0 + d1 * d1 + d2 * d2
                    rj = rad[j]
                    lim = two_r + rj + ovl
                    if dd <= lim * lim:
                        dist = np.sqrt(dd)
                        gj = dist - ri - rj
                        if slab and not (gj <= delta and gj <= 2.0 * r + atol):
                            # not a parent: kept only if near enough the plane to block
                            u = pn0 * p0 + pn1 * p1 + pn2 * p2 - ph
                            if abs(u) > r + rj + 4.0 * atol + ovl:
                                continue
                        if m >= cap:
                            return -1
                        lpos[m, 0] = p0
                        lpos[m, 1] = p1
                        lpos[m, 2] = p2
                        lrad[m] = rj
                        lidx[m] = j
                        key[m] = dist - rj
                        gap[m] = gj
                        m += 1
    return m


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _before(m, q, key, lidx, lpos):
    """Whether local sphere m comes before local sphere q among the parents: the nearer
    surface (smaller ``key``) first; on a tie -- every parent tangent to the front sphere
    has key ``r_i`` up to round-off, so ties are common -- the older sphere (smaller index)
    first, and for two periodic images of one sphere the smaller centre (x, then y, z)."""
    if key[m] != key[q]:
        return key[m] < key[q]
    if lidx[m] != lidx[q]:
        return lidx[m] < lidx[q]
    for c in range(3):
        if lpos[m, c] != lpos[q, c]:
            return lpos[m, c] < lpos[q, c]
    return False


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _parents(nloc, r, loc, wk, delta, atol):
    """The local spheres that are parents of the attempt (surface gap to the front sphere
    at most ``delta`` and at most ``2 r + atol``) into ``wk.order``, in the order of
    :func:`_before`, a total order on the spheres and their images, so the parents' order
    does not depend on the order the gather found them in (the cell list's layout).
    Returns their number."""
    key, gap, order = wk.key, wk.gap, wk.order
    lidx, lpos = loc.lidx, loc.lpos
    cnt = 0
    lim = 2.0 * r + atol
    for m in range(nloc):
        g = gap[m]
        if g <= delta and g <= lim:
            # insertion into the sorted prefix (a handful of parents)
            j = cnt
            while j > 0 and _before(m, order[j - 1], key, lidx, lpos):
                order[j] = order[j - 1]
                j -= 1
            order[j] = m
            cnt += 1
    return cnt


@numba.njit(cache=True, _nrt=False)
def _attempt(i, r, start, sph, reg, tol, loc, out):
    """Try to place a sphere of radius r tangent to front sphere i and its parents.

    Candidate centres are tried from a random starting triplet (``start`` in [0, 1));
    up to ``out.shape[0]`` free ones are written to ``out``. Returns their number, or
    -1 when the neighbour buffers or the constraint tables are too small.

    The triplets are (i, a, b) for the parents a < b (the local spheres nearest first,
    then walls, then obstacles; see :func:`_parents`), taken in order from triplet
    ``int(start * ntrip)`` on, cyclically; each is solved by ``_triplets`` (each parent's
    plane computed once per attempt).

    Compiled once, not inlined into its callers, and without numba's runtime: no
    reference counting (the arrays are the caller's; even on borrowed arrays the counting
    calls had cost 12-15 % of a pack) and no allocation -- a constraint table too small
    for the rows returns -1, like full neighbour buffers (the caller grows both).
    """
    lo, L, per = sph.lo, sph.L, sph.per
    walls, obst, cplanes, req, nreq = reg
    delta, margin, ovl, atol = tol
    wk = loc.work
    if _own_image(r, sph.per, sph.L, ovl):
        return 0
    xi = sph.pos[i]
    ri = sph.rad[i]
    # the first required row, when it is a plane (a wall or a centre plane): every centre
    # lies within atol of n . x = h
    plane = (0.0, 0.0, 0.0, 0.0, 0.0)
    if nreq >= 1 and (req[0, 0] == 1 or req[0, 0] == 3):
        q = req[0, 1]
        if req[0, 0] == 1:
            plane = (walls[q, 0], walls[q, 1], walls[q, 2], walls[q, 3] + r + margin, 1.0)
        else:
            plane = (cplanes[q, 0], cplanes[q, 1], cplanes[q, 2], cplanes[q, 3], 1.0)
        # a centre within atol of the plane and of |x - xi| = ri + r needs xi within
        # ri + r + 2 atol of the plane: no triplet has a solution otherwise
        u = plane[0] * xi[0] + plane[1] * xi[1] + plane[2] * xi[2] - plane[3]
        if abs(u) > ri + r + 4.0 * atol:
            return 0
    nloc = _gather_near(xi, ri, r, i, sph, loc, tol, plane)
    if nloc < 0:
        return -1
    nsph = _parents(nloc, r, loc, wk, delta, atol)
    # constraint rows: 0 the front sphere, 1..npar the parents, then the required rows
    nrows = nsph + walls.shape[0] + obst.shape[0] + 3
    rows, planes, state = wk.rows, wk.planes, wk.state
    if nrows > rows.shape[0]:
        return -1
    rows[0, 0] = 0.0
    rows[0, 1] = xi[0]
    rows[0, 2] = xi[1]
    rows[0, 3] = xi[2]
    rows[0, 4] = ri + r
    npar = 0
    for s in range(nsph):
        npar += 1
        _row(0, wk.order[s], r, loc, reg, margin, rows, npar)
    for w in range(walls.shape[0]):
        if nreq >= 1 and req[0, 0] == 1 and req[0, 1] == w:
            continue
        gap = walls[w, 0] * xi[0] + walls[w, 1] * xi[1] + walls[w, 2] * xi[2] - walls[w, 3] - ri
        if gap <= delta and gap <= 2.0 * r + atol:
            npar += 1
            _row(1, w, r, loc, reg, margin, rows, npar)
    for o in range(obst.shape[0]):
        if nreq >= 1 and req[0, 0] == 2 and req[0, 1] == o:
            continue
        d0 = obst[o, 0] - xi[0]
        d1 = obst[o, 1] - xi[1]
        d2 = obst[o, 2] - xi[2]
        gap = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - obst[o, 3] - ri
        if gap <= delta and gap <= 2.0 * r + atol:
            npar += 1
            _row(2, o, r, loc, reg, margin, rows, npar)
    for q in range(nreq):
        _row(req[q, 0], req[q, 1], r, loc, reg, margin, rows, npar + 1 + q)
    if nreq == 0:
        ntrip = npar * (npar - 1) // 2
    elif nreq == 1:
        ntrip = npar
    else:
        ntrip = 1
    if ntrip == 0:
        return 0
    rho = ri + r
    if not (rho > 0.0):
        return 0
    for k in range(1, npar + nreq + 1):
        state[k] = 0
    if plane[4] > 0.0:
        # a parent sphere farther than r + r_j + 2 atol from the plane touches no centre on
        # it: its triplets have no solution (as _cut would find)
        for k in range(1, nsph + 1):
            u = plane[0] * rows[k, 1] + plane[1] * rows[k, 2] + plane[2] * rows[k, 3] - plane[3]
            if abs(u) > rows[k, 4] + 4.0 * atol:
                state[k] = 2
    sol, x = wk.sol, wk.x
    s0 = int(start * ntrip)
    if s0 >= ntrip:
        s0 = ntrip - 1
    # the pair (a, b), a < b, of triplet s0 (nreq = 0), advanced in step with the triplet
    a = 0
    b = 1
    if nreq == 0:
        rem = s0
        while rem >= npar - 1 - a:
            rem -= npar - 1 - a
            a += 1
        b = a + 1 + rem
    nout = 0
    for t in range(ntrip):
        if nreq == 0:
            ra = a + 1
            rb = b + 1
            b += 1
            if b >= npar:
                a += 1
                b = a + 1
                if a >= npar - 1:
                    a = 0
                    b = 1
        elif nreq == 1:
            ra = (s0 + t) % ntrip + 1
            rb = npar + 1
        else:
            ra = npar + 1
            rb = npar + 2
        for k in (ra, rb):
            if state[k] == 0:
                state[k] = 1 if _reduce(rows, k, xi[0], xi[1], xi[2], rho, atol, planes) else 2
        if state[ra] == 2 or state[rb] == 2 or _too_far(rows, ra, rb, atol):
            continue
        k = _cut(rows, planes, 0, ra, rb, atol, sol)
        for s in range(k):
            x[0] = sol[s, 0]
            x[1] = sol[s, 1]
            x[2] = sol[s, 2]
            # a centre required on an axis-aligned plane is put exactly on it
            for q in range(nreq):
                if req[q, 0] == 3:
                    for c in range(3):
                        if cplanes[req[q, 1], c] == 1.0:
                            x[c] = cplanes[req[q, 1], 3]
            if _free(x, r, loc.lpos, loc.lrad, nloc, walls, obst, ovl):
                for c in range(3):
                    v = x[c]
                    if per[c]:
                        v = lo[c] + (v - lo[c]) % L[c]
                        if v >= lo[c] + L[c]:
                            v = lo[c]
                    out[nout, c] = v
                nout += 1
                if nout >= out.shape[0]:
                    return nout
    return nout


@numba.njit(cache=True)
def _is_free(x, r, sph, reg, tol, loc):
    """Whether a sphere (x, r) fits (no overlap, inside walls, outside obstacles); -1 if
    the buffers are too small."""
    if _own_image(r, sph.per, sph.L, tol.ovl):
        return 0
    nloc = _gather(x, r + sph.rmax + tol.ovl, -1, sph, loc)
    if nloc < 0:
        return -1
    return 1 if _free(x, r, loc.lpos, loc.lrad, nloc, reg.walls, reg.obst, tol.ovl) else 0


#: a radius below r_low is tried at this many random front spheres at most
TINY_TRIES = 64
#: picks from a radius's own cap bucket (caps there may or may not exceed it)
PARTIAL_TRIES = 64


# --- the front, bucketed by cap ------------------------------------------------------------
# members[b, :counts[b]] are the front spheres whose cap (smallest radius that failed at
# them) lies in bucket b = searchsorted(edges, cap, "right"); the last bucket holds
# never-failed spheres (cap = inf). A sphere whose cap drops below r_low leaves the front.

@numba.njit(cache=True, forceinline=True, _nrt=False)
def _bucket(edges, c):
    if c == np.inf:
        return edges.shape[0]
    return np.searchsorted(edges, c, side="right")


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _put(i, b, front):
    members, counts, where_b, where_k = front.members, front.counts, front.where_b, front.where_k
    k = counts[b]
    members[b, k] = i
    counts[b] = k + 1
    where_b[i] = b
    where_k[i] = k


@numba.njit(cache=True)
def _put_all(idx, b, front):
    """:func:`_put` of every sphere of ``idx`` in order (a stage's first front); called
    from Python with ``front`` a plain tuple (see :func:`_attempt_call`)."""
    fr = Front(*borrow(front))
    for i in idx:
        _put(i, b, fr)


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _remove(i, front):
    members, counts, where_b, where_k = front.members, front.counts, front.where_b, front.where_k
    b = where_b[i]
    if b < 0:
        return
    k = where_k[i]
    last = members[b, counts[b] - 1]
    members[b, k] = last
    where_k[last] = k
    counts[b] -= 1
    where_b[i] = -1
    where_k[i] = -1


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _fail(i, r, front):
    """Radius r failed at sphere i: lower its cap (and drop it below r_low)."""
    if r < front.cap[i]:
        front.cap[i] = r
        _remove(i, front)
        if r >= front.r_low:
            _put(i, _bucket(front.edges, r), front)


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _search_uniforms(r, front):
    """The most uniforms :func:`_place` can use for radius r: two per pick, a pick per
    front sphere whose cap is above r's bucket (each fails at most once: its cap drops to
    r) and ``PARTIAL_TRIES`` in r's own bucket, or ``TINY_TRIES`` below ``r_low``."""
    counts = front.counts
    if r < front.r_low:
        return 2 * TINY_TRIES
    above = 0
    for b in range(_bucket(front.edges, r) + 1, counts.shape[0]):
        above += counts[b]
    return 2 * (above + PARTIAL_TRIES)


@numba.njit(cache=True, _nrt=False)
def _place(r, front, draws, sph, reg, tol, loc, out):
    """Find a front sphere where radius r fits: random ones whose cap surely exceeds r
    first, then those of r's own bucket with cap > r.

    Returns (status, i, k): status 1 = fits at front sphere i (k centres in out), 0 = fits
    nowhere, -1 = neighbour buffers too small, -2 = uniforms ``us`` used up (ui[0] is
    the next one to use). Failures are recorded in the buckets as they happen. Compiled
    without numba's runtime, as :func:`_attempt` (no reference counting; it allocates
    nothing).
    """
    edges, cap, members, counts, r_low = front.edges, front.cap, front.members, front.counts, front.r_low
    us, ui, nat = draws
    nb = counts.shape[0]
    if _own_image(r, sph.per, sph.L, tol.ovl):
        # wider than a period: it would overlap its own image wherever it went
        return 0, -1, 0
    if r < r_low:
        # a radius below r_low says little about bigger ones (it needs parents closer than
        # 2r): try it at up to TINY_TRIES random front spheres, recording nothing
        total = 0
        for b in range(nb):
            total += counts[b]
        for _ in range(min(TINY_TRIES, total)):
            if ui[0] + 2 > us.shape[0]:
                return -2, -1, 0
            k = min(int(us[ui[0]] * total), total - 1)
            start = us[ui[0] + 1]
            ui[0] += 2
            b = 0
            while k >= counts[b]:
                k -= counts[b]
                b += 1
            i = np.int64(members[b, k])   # int32 table; _attempt's i is int64
            nat[0] += 1
            kk = _attempt(i, r, start, sph, reg, tol, loc, out)
            if kk != 0:
                return (1 if kk > 0 else -1), i, kk
        return 0, -1, 0
    br = _bucket(edges, r)
    while True:
        total = 0
        for b in range(br + 1, nb):
            total += counts[b]
        if total == 0:
            break
        if ui[0] + 2 > us.shape[0]:
            return -2, -1, 0
        k = int(us[ui[0]] * total)
        start = us[ui[0] + 1]
        ui[0] += 2
        if k >= total:
            k = total - 1
        b = br + 1
        while k >= counts[b]:
            k -= counts[b]
            b += 1
        i = np.int64(members[b, k])   # int32 table; _attempt's i is int64
        nat[0] += 1
        kk = _attempt(i, r, start, sph, reg, tol, loc, out)
        if kk < 0:
            return -1, i, 0
        if kk > 0:
            return 1, i, kk
        _fail(i, r, front)
    if br < nb and counts[br] > 0:
        # r's own bucket: random members whose cap exceeds r (at most PARTIAL_TRIES picks,
        # so a crowded bucket does not cost O(bucket) per radius)
        for _ in range(PARTIAL_TRIES):
            nbr = counts[br]
            if nbr == 0:
                break
            if ui[0] + 2 > us.shape[0]:
                return -2, -1, 0
            k = min(int(us[ui[0]] * nbr), nbr - 1)
            start = us[ui[0] + 1]
            ui[0] += 2
            i = np.int64(members[br, k])   # int32 table; _attempt's i is int64
            if not (cap[i] > r):
                continue
            nat[0] += 1
            kk = _attempt(i, r, start, sph, reg, tol, loc, out)
            if kk < 0:
                return -1, i, 0
            if kk > 0:
                return 1, i, kk
            _fail(i, r, front)
    return 0, -1, 0


@numba.njit(cache=True, inline="always")
def _local(loc):
    """A :class:`Local` from the plain tuple ``(lpos, lrad, lidx, tuple(work))``."""
    return Local(loc[0], loc[1], loc[2], Work(*loc[3]))


@numba.njit(cache=True)
def _attempt_call(i, r, start, sph, reg, tol, loc, out):
    """:func:`_attempt` called from Python, with each record passed as ``tuple(record)``.

    numba types a plain tuple in C but a namedtuple in Python (measured: dispatch of the
    records took about twice that of 34 plain arguments); the records are rebuilt by
    name here, at no cost. (A fill stage calls no kernel per radius: :func:`_grow`.)
    """
    return _attempt(i, r, start, Spheres(*borrow(sph)), Region(*borrow(reg)), Tolerances(*tol),
                    _local(borrow(loc)), borrow(out))


@numba.njit(cache=True)
def _grow_call(stage, rules, front, draws, radii, sph, reg, tol, loc, out):
    """:func:`_grow` called from Python, records passed as tuples (see :func:`_attempt_call`;
    measured: a stage's call with fresh records cost about 60 us of dispatch, with tuples
    about 5); their arrays are borrowed (:mod:`._borrow`: no reference counting inside)."""
    return _grow(Stage(*borrow(stage)), Rules(*rules), Front(*borrow(front)),
                 Draws(*borrow(draws)), Radii(*borrow(radii)), Spheres(*borrow(sph)),
                 Region(*borrow(reg)), Tolerances(*tol), _local(borrow(loc)), borrow(out))


@numba.njit(cache=True)
def _is_free_call(x, r, sph, reg, tol, loc):
    """:func:`_is_free` called from Python, records passed as tuples (see :func:`_attempt_call`)."""
    return _is_free(borrow(x), r, Spheres(*borrow(sph)), Region(*borrow(reg)), Tolerances(*tol),
                    _local(borrow(loc)))


# --- one fill stage in one call ------------------------------------------------------------
# The loop of ``Engine.grow`` (``_driver.py``).
#
# The whole stage -- goal test, radius draw, placement search, storing the sphere and
# putting it on the front -- runs in one call of :func:`_grow`, so a radius costs no Python
# call (the fixed cost that dominated small beds). The kernel returns to Python only for
# what it cannot do itself, and is called again to resume where it stopped (the state
# lives in :class:`Stage`):
#
# * ``NEED_RADII``: the block of drawn radii is used up (Python draws the next block from
#   the law with the Generator);
# * ``NEED_UNIFORMS``: the block of uniforms of :class:`Draws` is used up;
# * ``NEED_LOCAL``: the neighbour buffers are too small;
# * ``NEED_ROOM``: the sphere arrays, the front arrays or a cell of the cell list are full;
# * ``CHECK``: ``out[:k]`` holds candidate centres for the domain's exact ``inside`` test
#   (a domain known only by its signed distance);
# * ``DONE``: the stage ended (``Stage.ist[REASON]`` says why).
#
# Python draws radii and uniforms from the Generator in exactly the order of the former
# per-radius loop, so positions are bit for bit those of that loop.

# returned statuses
DONE, NEED_RADII, NEED_UNIFORMS, NEED_LOCAL, NEED_ROOM, CHECK, MORE_UNIFORMS = range(7)
# (``MORE_UNIFORMS``: the block ``Draws.us`` is drawn only up to ``ui[1]``, fewer than the
# next search may use, ``ui[2]`` (:func:`_search_uniforms`), so Python draws more of the
# same block before it starts, and no search is cut short but at the block's end, as when
# the block is drawn whole.)
# phases (Stage.ist[PHASE]): at the loop's top, retrying deferred radius q, placing a
# new radius, waiting for the inside test, storing the candidate in out[0], drawing a radius
TOP, DEFER, NEW, CHECKING, COMMIT, DRAW = 0, 1, 2, 3, 4, 5
# Stage.ist fields
PHASE, FROM, Q, NDEF, PLACED, DISCARDED, FAILURES, REASON, N, FRONT_I, NOUT = range(11)
# Stage.fst fields: radius being placed, solid volume (m3), covered face area (m2), rmax (m)
R, SOLID, COVERED, RMAX = range(4)
# stop reasons
GOAL, EXHAUSTED, DEFERRED_STUCK, NO_FIT = 0, 1, 2, 3
REASONS = ("goal", "front exhausted", "deferred radii do not fit", "no further sphere fits")
# goal kinds
NO_GOAL, AREA_GOAL, VOLUME_GOAL = 0, 2, 3


class Stage(NamedTuple):
    """The resumable state of one stage: ints ``ist`` (11,) and floats ``fst`` (4,) (fields
    named above), and the deferred radii ``deferred`` (max_deferred + 1,) m."""

    ist: np.ndarray
    fst: np.ndarray
    deferred: np.ndarray


class Rules(NamedTuple):
    """What ends the stage: goal kind (0 none, 2 covered area, 3 solid volume) and
    ``target`` (m2 or m3); ``max_failures`` radii in a row that fit nowhere;
    ``correct_bias``/``max_deferred`` (see the packers); ``check`` whether candidates go
    to Python's inside test; ``two``, ``three`` the exponents 2.0, 3.0 (read at run time,
    so ``r ** two`` is the C library's ``pow``, as in Python)."""

    goal: int
    target: float
    max_failures: int
    correct_bias: bool
    max_deferred: int
    check: bool
    two: float
    three: float


class Radii(NamedTuple):
    """A block of drawn radii ``buf`` (m) and ``kd`` (2,): the next one to use, the number
    drawn so far."""

    buf: np.ndarray
    kd: np.ndarray


@numba.njit(cache=True)
def _reached(stage, rules):
    if rules.goal == AREA_GOAL:
        return stage.fst[COVERED] >= rules.target
    if rules.goal == VOLUME_GOAL:
        return stage.fst[SOLID] >= rules.target
    return False


@numba.njit(cache=True)
def _store(x, r, stage, rules, front, sph):
    """Store sphere (x, r) as the engine's ``add`` does (periodic axes wrapped with fmod) and
    put it on the front; False (nothing stored) when an array or its cell is full."""
    ist, fst = stage.ist, stage.fst
    lo, L, per = sph.lo, sph.L, sph.per
    n = ist[N]
    if n >= sph.rad.shape[0] or n >= front.cap.shape[0]:
        return False
    y = np.empty(3)
    for a in range(3):
        v = x[a]
        if per[a]:
            v = lo[a] + np.fmod(x[a] - lo[a], L[a])   # exact, as math.fmod
            if v < lo[a]:
                v += L[a]
            if v >= lo[a] + L[a]:
                v = lo[a]
        y[a] = v
    c = _cell_of(y, lo, sph.csize, sph.gdim, per)
    k = sph.ccount[c]
    if k >= sph.cells.shape[1]:
        return False
    sph.pos[n, 0] = y[0]
    sph.pos[n, 1] = y[1]
    sph.pos[n, 2] = y[2]
    sph.rad[n] = r
    sph.cells[c, k] = n
    sph.ccount[c] = k + 1
    ist[N] = n + 1
    fst[RMAX] = max(fst[RMAX], r)
    fst[SOLID] += 4.0 / 3.0 * math.pi * r ** rules.three
    front.cap[n] = np.inf
    _put(n, front.counts.shape[0] - 1, front)
    if rules.goal == AREA_GOAL:
        fst[COVERED] += math.pi * r ** rules.two
    ist[PLACED] += 1
    return True


@numba.njit(cache=True)
def _settle(placed, stage, rules):
    """Book the outcome of placing the radius of phase ``ist[FROM]``; returns True when the
    stage ends (reason set)."""
    ist, fst, deferred = stage.ist, stage.fst, stage.deferred
    came = ist[FROM]
    if came == DEFER:
        if placed:
            q = ist[Q]
            for t in range(q, ist[NDEF] - 1):
                deferred[t] = deferred[t + 1]
            ist[NDEF] -= 1
            ist[FAILURES] = 0
            ist[PHASE] = TOP
        else:
            ist[Q] += 1
            ist[PHASE] = DEFER
        return False
    if placed:
        ist[FAILURES] = 0
        ist[PHASE] = TOP
        return False
    ist[FAILURES] += 1
    if rules.correct_bias:
        deferred[ist[NDEF]] = fst[R]
        ist[NDEF] += 1
    else:
        ist[DISCARDED] += 1
    ist[PHASE] = TOP
    if ist[FAILURES] >= rules.max_failures:
        ist[REASON] = NO_FIT
        return True
    return False


@numba.njit(cache=True)
def _grow(stage, rules, front, draws, radii, sph, reg, tol, loc, out):
    """Run (or resume) one stage until it ends or needs Python; returns the status.

    The loop is the paper's fill loop (Sections 2.1, 3): while the goal is not reached
    and the front is not empty, retry deferred radii (``correct_bias``), else draw a radius
    and search the front for a place (:func:`~._kernels._place`).
    """
    ist, fst, deferred = stage.ist, stage.fst, stage.deferred
    while True:
        sph = Spheres(sph.pos, sph.rad, sph.cells, sph.ccount, sph.lo, sph.L, sph.csize,
                      sph.gdim, sph.per, fst[RMAX])
        ph = ist[PHASE]
        if ph == TOP:
            if _reached(stage, rules):
                ist[REASON] = GOAL
                return DONE
            total = 0
            for b in range(front.counts.shape[0]):
                total += front.counts[b]
            if total == 0:
                ist[REASON] = EXHAUSTED
                return DONE
            if rules.correct_bias and ist[NDEF] > 0:
                ist[Q] = 0
                ist[PHASE] = DEFER
                continue
            ph = DRAW
        elif ph == DEFER and ist[Q] >= ist[NDEF]:
            # no deferred radius fits
            if ist[NDEF] >= rules.max_deferred:
                ist[REASON] = DEFERRED_STUCK
                return DONE
            ph = DRAW
        if ph == DRAW:
            k = radii.kd[0]
            if k >= radii.buf.shape[0]:
                ist[PHASE] = DRAW
                return NEED_RADII
            fst[R] = radii.buf[k]
            radii.kd[0] = k + 1
            radii.kd[1] += 1
            ist[PHASE] = NEW
            continue
        if ph == DEFER or ph == NEW:
            r = deferred[ist[Q]] if ph == DEFER else fst[R]
            ui = draws.ui
            if ui.shape[0] > 1 and ui[1] < draws.us.shape[0]:
                need = ui[0] + _search_uniforms(r, front)
                if need > ui[1]:
                    ui[2] = need
                    ist[PHASE] = ph
                    return MORE_UNIFORMS
            status, i, k = _place(r, front, draws, sph, reg, tol, loc, out)
            if status == -2:
                return NEED_UNIFORMS
            if status == -1:
                return NEED_LOCAL
            ist[FROM] = ph
            if status == 0:
                if _settle(False, stage, rules):
                    return DONE
                continue
            if rules.check:
                ist[FRONT_I] = i
                ist[NOUT] = k
                ist[PHASE] = CHECKING
                return CHECK
            ist[PHASE] = COMMIT
            continue
        if ph == COMMIT:
            came = ist[FROM]
            r = deferred[ist[Q]] if came == DEFER else fst[R]
            if not _store(out[0], r, stage, rules, front, sph):
                return NEED_ROOM
            if _settle(True, stage, rules):
                return DONE
            continue
        # CHECKING: Python answers by setting the phase (COMMIT, or FROM after _fail)
        return CHECK
