"""Numba kernels of the placement engine: a cell list and the placement attempt.

All arrays are plain numpy; the engine (``_driver.py``) owns them and hands them over in
named records (namedtuples, which numba compiles into structs read by field name):
:class:`Spheres` (the spheres and their cell list), :class:`Region` (walls, obstacles,
centre planes and the required rows), :class:`Tolerances`, :class:`Local` (neighbour
buffers), :class:`Front` (the front, bucketed by cap) and :class:`Draws` (uniforms and
counters). Lengths in metres.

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
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .tangency import _solve3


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


class Local(NamedTuple):
    """Neighbour buffers: centres ``lpos`` (m, 3), radii ``lrad`` (m,), indices ``lidx`` (m,)."""

    lpos: np.ndarray
    lrad: np.ndarray
    lidx: np.ndarray


class Front(NamedTuple):
    """The front bucketed by cap (see :func:`_bucket`): bucket ``edges`` (m), per sphere its
    ``cap`` (m) and place ``where_b, where_k`` in ``members`` (buckets, m) with ``counts``
    (buckets,); radii below ``r_low`` (m) lower no cap."""

    edges: np.ndarray
    cap: np.ndarray
    members: np.ndarray
    counts: np.ndarray
    where_b: np.ndarray
    where_k: np.ndarray
    r_low: float


class Draws(NamedTuple):
    """Uniforms ``us`` with the next one to use ``ui`` (1,), and the attempt counter ``nat`` (1,)."""

    us: np.ndarray
    ui: np.ndarray
    nat: np.ndarray


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def _gather(x, reach, skip, sph, loc):
    """Spheres (all periodic images) whose centre is within ``reach`` of x, into ``loc``.

    Sphere ``skip`` is left out (its zero-shift image only). Returns the count, or -1
    when the buffers are too small.
    """
    pos, rad, cells, ccount, lo, L, csize, gdim, per = sph[:9]
    lpos, lrad, lidx = loc
    base = np.empty(3, np.int64)
    kk = np.empty(3, np.int64)
    for a in range(3):
        base[a] = int(np.floor((x[a] - lo[a]) / csize[a]))
        if not per[a]:
            base[a] = min(max(base[a], 0), gdim[a] - 1)
        kk[a] = int(np.ceil(reach / csize[a]))
    m = 0
    cap = lpos.shape[0]
    r2 = reach * reach
    for o0 in range(-kk[0], kk[0] + 1):
        c0 = base[0] + o0
        s0 = 0.0
        if per[0]:
            q = c0 // gdim[0]
            s0 = q * L[0]
            c0 -= q * gdim[0]
        elif c0 < 0 or c0 >= gdim[0]:
            continue
        for o1 in range(-kk[1], kk[1] + 1):
            c1 = base[1] + o1
            s1 = 0.0
            if per[1]:
                q = c1 // gdim[1]
                s1 = q * L[1]
                c1 -= q * gdim[1]
            elif c1 < 0 or c1 >= gdim[1]:
                continue
            for o2 in range(-kk[2], kk[2] + 1):
                c2 = base[2] + o2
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


@numba.njit(cache=True)
def _row(kind, idx, r, loc, reg, margin, row):
    """Fill one constraint row for a new sphere of radius r."""
    lpos, lrad = loc.lpos, loc.lrad
    walls, obst, cplanes = reg.walls, reg.obst, reg.cplanes
    if kind == 0:
        row[0] = 0.0
        row[1] = lpos[idx, 0]
        row[2] = lpos[idx, 1]
        row[3] = lpos[idx, 2]
        row[4] = lrad[idx] + r
    elif kind == 1:
        row[0] = 1.0
        row[1] = walls[idx, 0]
        row[2] = walls[idx, 1]
        row[3] = walls[idx, 2]
        row[4] = walls[idx, 3] + r + margin
    elif kind == 2:
        row[0] = 0.0
        row[1] = obst[idx, 0]
        row[2] = obst[idx, 1]
        row[3] = obst[idx, 2]
        row[4] = obst[idx, 3] + margin + r
    else:
        row[0] = 1.0
        row[1] = cplanes[idx, 0]
        row[2] = cplanes[idx, 1]
        row[3] = cplanes[idx, 2]
        row[4] = cplanes[idx, 3]


@numba.njit(cache=True)
def _free(x, r, loc, nloc, reg, ovl):
    """Whether a sphere (x, r) overlaps no local sphere and lies inside walls/obstacles.

    The local list is nearest-first (see :func:`_attempt`), so a blocker is found early.
    """
    lpos, lrad = loc.lpos, loc.lrad
    walls, obst = reg.walls, reg.obst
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


@numba.njit(cache=True)
def _attempt(i, r, start, sph, reg, tol, loc, out):
    """Try to place a sphere of radius r tangent to front sphere i and its parents.

    Candidate centres are tried from a random starting triplet (``start`` in [0, 1));
    up to ``out.shape[0]`` free ones are written to ``out``. Returns their number, or
    -1 when the neighbour buffers are too small.
    """
    lo, L, per = sph.lo, sph.L, sph.per
    walls, obst, cplanes, req, nreq = reg
    delta, margin, ovl, atol = tol
    lpos, lrad, lidx = loc
    xi = sph.pos[i]
    ri = sph.rad[i]
    reach = ri + 2.0 * r + sph.rmax + ovl
    nloc = _gather(xi, reach, i, sph, loc)
    if nloc < 0:
        return -1
    # keep only spheres that can block a centre touching sphere i (own radius, not rmax)
    m2 = 0
    for m in range(nloc):
        d0 = lpos[m, 0] - xi[0]
        d1 = lpos[m, 1] - xi[1]
        d2 = lpos[m, 2] - xi[2]
        lim = ri + 2.0 * r + lrad[m] + ovl
        if d0 * d0 + d1 * d1 + d2 * d2 <= lim * lim:
            lpos[m2, 0] = lpos[m, 0]
            lpos[m2, 1] = lpos[m, 1]
            lpos[m2, 2] = lpos[m, 2]
            lrad[m2] = lrad[m]
            lidx[m2] = lidx[m]
            m2 += 1
    nloc = m2
    # nearest surfaces first: the likely blockers of a candidate touching sphere i
    if nloc > 1:
        key = np.empty(nloc)
        for m in range(nloc):
            d0 = lpos[m, 0] - xi[0]
            d1 = lpos[m, 1] - xi[1]
            d2 = lpos[m, 2] - xi[2]
            key[m] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - lrad[m]
        order = np.argsort(key)
        tp = lpos[:nloc].copy()
        tr = lrad[:nloc].copy()
        ti = lidx[:nloc].copy()
        for m in range(nloc):
            lpos[m, 0] = tp[order[m], 0]
            lpos[m, 1] = tp[order[m], 1]
            lpos[m, 2] = tp[order[m], 2]
            lrad[m] = tr[order[m]]
            lidx[m] = ti[order[m]]
    # parents: (kind, index) with kind 0 local sphere, 1 wall, 2 obstacle
    npar_max = nloc + walls.shape[0] + obst.shape[0]
    pk = np.empty(npar_max, np.int64)
    pi = np.empty(npar_max, np.int64)
    npar = 0
    for m in range(nloc):
        d0 = lpos[m, 0] - xi[0]
        d1 = lpos[m, 1] - xi[1]
        d2 = lpos[m, 2] - xi[2]
        gap = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - ri - lrad[m]
        if gap <= delta and gap <= 2.0 * r + atol:
            pk[npar] = 0
            pi[npar] = m
            npar += 1
    for w in range(walls.shape[0]):
        if nreq >= 1 and req[0, 0] == 1 and req[0, 1] == w:
            continue
        gap = walls[w, 0] * xi[0] + walls[w, 1] * xi[1] + walls[w, 2] * xi[2] - walls[w, 3] - ri
        if gap <= delta and gap <= 2.0 * r + atol:
            pk[npar] = 1
            pi[npar] = w
            npar += 1
    for o in range(obst.shape[0]):
        if nreq >= 1 and req[0, 0] == 2 and req[0, 1] == o:
            continue
        d0 = obst[o, 0] - xi[0]
        d1 = obst[o, 1] - xi[1]
        d2 = obst[o, 2] - xi[2]
        gap = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - obst[o, 3] - ri
        if gap <= delta and gap <= 2.0 * r + atol:
            pk[npar] = 2
            pi[npar] = o
            npar += 1
    if nreq == 0:
        ntrip = npar * (npar - 1) // 2
    elif nreq == 1:
        ntrip = npar
    else:
        ntrip = 1
    if ntrip == 0:
        return 0
    cons = np.empty((3, 5))
    sol = np.empty((2, 3))
    x = np.empty(3)
    cons[0, 0] = 0.0
    cons[0, 1] = xi[0]
    cons[0, 2] = xi[1]
    cons[0, 3] = xi[2]
    cons[0, 4] = ri + r
    s0 = int(start * ntrip)
    if s0 >= ntrip:
        s0 = ntrip - 1
    nout = 0
    for t in range(ntrip):
        tt = (s0 + t) % ntrip
        if nreq == 0:
            # map tt to a pair (a, b), a < b
            a = 0
            rem = tt
            while rem >= npar - 1 - a:
                rem -= npar - 1 - a
                a += 1
            b = a + 1 + rem
            _row(pk[a], pi[a], r, loc, reg, margin, cons[1])
            _row(pk[b], pi[b], r, loc, reg, margin, cons[2])
        elif nreq == 1:
            _row(pk[tt], pi[tt], r, loc, reg, margin, cons[1])
            _row(req[0, 0], req[0, 1], r, loc, reg, margin, cons[2])
        else:
            _row(req[0, 0], req[0, 1], r, loc, reg, margin, cons[1])
            _row(req[1, 0], req[1, 1], r, loc, reg, margin, cons[2])
        k = _solve3(cons, atol, sol)
        for s in range(k):
            x[0] = sol[s, 0]
            x[1] = sol[s, 1]
            x[2] = sol[s, 2]
            # a centre required on an axis-aligned plane is put exactly on it
            for q in range(nreq):
                if req[q, 0] == 3:
                    for a in range(3):
                        if cplanes[req[q, 1], a] == 1.0:
                            x[a] = cplanes[req[q, 1], 3]
            if _free(x, r, loc, nloc, reg, ovl):
                for a in range(3):
                    v = x[a]
                    if per[a]:
                        v = lo[a] + (v - lo[a]) % L[a]
                        if v >= lo[a] + L[a]:
                            v = lo[a]
                    out[nout, a] = v
                nout += 1
                if nout >= out.shape[0]:
                    return nout
    return nout


@numba.njit(cache=True)
def _is_free(x, r, sph, reg, tol, loc):
    """Whether a sphere (x, r) fits (no overlap, inside walls, outside obstacles); -1 if
    the buffers are too small."""
    nloc = _gather(x, r + sph.rmax + tol.ovl, -1, sph, loc)
    if nloc < 0:
        return -1
    return 1 if _free(x, r, loc, nloc, reg, tol.ovl) else 0


#: a radius below r_low is tried at this many random front spheres at most
TINY_TRIES = 64
#: picks from a radius's own cap bucket (caps there may or may not exceed it)
PARTIAL_TRIES = 64


# --- the front, bucketed by cap ------------------------------------------------------------
# members[b, :counts[b]] are the front spheres whose cap (smallest radius that failed at
# them) lies in bucket b = searchsorted(edges, cap, "right"); the last bucket holds
# never-failed spheres (cap = inf). A sphere whose cap drops below r_low leaves the front.

@numba.njit(cache=True)
def _bucket(edges, c):
    if c == np.inf:
        return edges.shape[0]
    return np.searchsorted(edges, c, side="right")


@numba.njit(cache=True)
def _put(i, b, front):
    members, counts, where_b, where_k = front.members, front.counts, front.where_b, front.where_k
    k = counts[b]
    members[b, k] = i
    counts[b] = k + 1
    where_b[i] = b
    where_k[i] = k


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def _fail(i, r, front):
    """Radius r failed at sphere i: lower its cap (and drop it below r_low)."""
    if r < front.cap[i]:
        front.cap[i] = r
        _remove(i, front)
        if r >= front.r_low:
            _put(i, _bucket(front.edges, r), front)


@numba.njit(cache=True)
def _place(r, front, draws, sph, reg, tol, loc, out):
    """Find a front sphere where radius r fits: random ones whose cap surely exceeds r
    first, then those of r's own bucket with cap > r.

    Returns (status, i, k): status 1 = fits at front sphere i (k centres in out), 0 = fits
    nowhere, -1 = neighbour buffers too small, -2 = uniforms ``us`` used up (ui[0] is
    the next one to use). Failures are recorded in the buckets as they happen.
    """
    edges, cap, members, counts, r_low = front.edges, front.cap, front.members, front.counts, front.r_low
    us, ui, nat = draws
    nb = counts.shape[0]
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
            i = members[b, k]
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
        i = members[b, k]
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
            i = members[br, k]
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


@numba.njit(cache=True)
def _attempt_call(i, r, start, sph, reg, tol, loc, out):
    """:func:`_attempt` called from Python, with each record passed as ``tuple(record)``.

    numba types a plain tuple in C but a namedtuple in Python (measured: dispatch of the
    records took about twice that of 34 plain arguments); the records are rebuilt by
    name here, at no cost. (A fill stage calls no kernel per radius: ``_grow._grow``.)
    """
    return _attempt(i, r, start, Spheres(*sph), Region(*reg), Tolerances(*tol), Local(*loc), out)


@numba.njit(cache=True)
def _is_free_call(x, r, sph, reg, tol, loc):
    """:func:`_is_free` called from Python, records passed as tuples (see :func:`_attempt_call`)."""
    return _is_free(x, r, Spheres(*sph), Region(*reg), Tolerances(*tol), Local(*loc))
