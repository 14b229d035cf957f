"""Neighbour lists of the dense packer: cell sort and half Verlet lists, in numba.

Lengths in units of the mean diameter (the driver scales), centres in the box ``[0, L)``
(periodic axes wrapped at every build; on other axes a sphere may stray a little outside,
its cell is then the edge cell). The driver keeps the spheres in cell order, so a cell's
spheres are contiguous in memory (:func:`cell_sort`, :func:`gather_rows`); the list holds
every pair within ``rs_i + rs_j + skin`` once (:func:`verlet_build`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _cell_of(x, n, h):
    c = int(math.floor(x / h))
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def cell_sort(x, ncell, h):
    """Counting sort of the centres ``x`` (N, 3) into a grid of ``ncell`` (3,) cells of
    sides ``h`` (3,): returns ``start`` (cells + 1,) and ``order`` (N,), the spheres of
    cell ``c`` being ``order[start[c]:start[c + 1]]`` (cells numbered x fastest)."""
    n = x.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cell = np.empty(n, np.int64)
    start = np.zeros(nc + 1, np.int64)
    for i in range(n):
        cx = _cell_of(x[i, 0], ncell[0], h[0])
        cy = _cell_of(x[i, 1], ncell[1], h[1])
        cz = _cell_of(x[i, 2], ncell[2], h[2])
        c = cx + ncell[0] * (cy + ncell[1] * cz)
        cell[i] = c
        start[c + 1] += 1
    for c in range(nc):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return start, order


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _axis_cells(c, n, periodic, out, reach=1):
    """The distinct cells within ``reach`` of cell ``c`` along one axis, in increasing
    order of offset (into ``out``, of size ``2 reach + 1`` at least); their count."""
    if periodic and n < 2 * reach + 1:
        for k in range(n):
            out[k] = k
        return n
    m = 0
    for d in range(-reach, reach + 1):
        k = c + d
        if periodic:
            if k < 0:
                k += n
            elif k >= n:
                k -= n
        elif k < 0 or k >= n:
            continue
        out[m] = k
        m += 1
    return m


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def gather_rows(a, order):
    """``a[order]`` for a 2-D float array (a copy, C order)."""
    out = np.empty((order.shape[0], a.shape[1]), a.dtype)
    for q in range(order.shape[0]):
        for k in range(a.shape[1]):
            out[q, k] = a[order[q], k]
    return out


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def wrap_into(x, L, per):
    """Fold the centres ``x`` into ``[0, L)`` along the periodic axes, in place."""
    for i in range(x.shape[0]):
        for a in range(3):
            if per[a]:
                v = x[i, a] % L[a]
                x[i, a] = v if v < L[a] else 0.0


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _stencil(cx, cy, cz, ncell, per, reach, cstart, ax, ay, az, lo, hi):
    """Index ranges (into cell-sorted spheres) of the cells within ``reach`` (3,) cells of
    cell ``(cx, cy, cz)``, runs of cells adjacent in memory merged; their count."""
    nx = _axis_cells(cx, ncell[0], per[0], ax, reach[0])
    ny = _axis_cells(cy, ncell[1], per[1], ay, reach[1])
    nz = _axis_cells(cz, ncell[2], per[2], az, reach[2])
    k = 0
    for kz in range(nz):
        for ky in range(ny):
            for kx in range(nx):
                cc = ax[kx] + ncell[0] * (ay[ky] + ncell[1] * az[kz])
                if k > 0 and hi[k - 1] == cstart[cc]:
                    hi[k - 1] = cstart[cc + 1]        # adjacent in memory: merge
                else:
                    lo[k] = cstart[cc]
                    hi[k] = cstart[cc + 1]
                    k += 1
    return k


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _gap(xa, c, d, h):
    """Distance along one axis from ``xa`` (in cell ``c``, of side ``h``) to the cell
    ``d`` cells away."""
    if d == 0:
        return 0.0
    if d > 0:
        return (c + d) * h - xa
    return xa - (c + d + 1) * h


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _stencil_near(xi, reach_d, cell, ncell, h, per, reach, cstart, axes, out):
    """:func:`_stencil` for one sphere at ``xi`` in ``cell`` = (cx, cy, cz): only the cells
    within ``reach_d`` of it (by the distance from ``xi`` to the cell's box); ``axes`` =
    (ax, ay, az) scratch cell indices per axis, ``out`` = (lo, hi) the index ranges."""
    cx, cy, cz = cell
    ax, ay, az = axes
    lo, hi = out
    wrap = np.empty(3, np.bool_)
    for a in range(3):
        wrap[a] = per[a] and ncell[a] < 2 * reach[a] + 1
    nx = _axis_cells(cx, ncell[0], per[0], ax, reach[0])
    ny = _axis_cells(cy, ncell[1], per[1], ay, reach[1])
    nz = _axis_cells(cz, ncell[2], per[2], az, reach[2])
    r2 = reach_d * reach_d
    k = 0
    for kz in range(nz):
        dz = 0.0 if wrap[2] else _gap(xi[2], cz, _offset(az[kz], cz, ncell[2], per[2]), h[2])
        for ky in range(ny):
            dy = 0.0 if wrap[1] else _gap(xi[1], cy, _offset(ay[ky], cy, ncell[1], per[1]),
                                          h[1])
            if dz * dz + dy * dy > r2:
                continue
            for kx in range(nx):
                dx = 0.0 if wrap[0] else _gap(xi[0], cx, _offset(ax[kx], cx, ncell[0], per[0]),
                                              h[0])
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                cc = ax[kx] + ncell[0] * (ay[ky] + ncell[1] * az[kz])
                if k > 0 and hi[k - 1] == cstart[cc]:
                    hi[k - 1] = cstart[cc + 1]
                else:
                    lo[k] = cstart[cc]
                    hi[k] = cstart[cc + 1]
                    k += 1
    return k


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _offset(cell, c, n, periodic):
    """Signed offset of ``cell`` from ``c`` on an axis of ``n`` cells (periodic: the
    shorter way round)."""
    d = cell - c
    if not periodic:
        return d
    if d > n // 2:
        d -= n
    elif d < -(n // 2):
        d += n
    return d


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def _build_sorted(x, rs, L, per, ncell, h, cstart, skin, nbr):
    """:func:`verlet_build` for centres in cell order (``cstart`` the cells' offsets).

    Cells may be narrower than the largest pair's reach: a sphere is *small* when
    ``2 rs + skin <= min(h)`` (any two small ones within reach are in adjacent cells) and
    *big* otherwise. A small ``i`` lists the small ``j > i`` of the 27 cells around it (of
    every run of cells adjacent in memory only the tail ``j > i``); a big ``i`` lists every
    small ``j`` and every big ``j > i`` within its own, wider stencil. Each pair once.
    """
    n = x.shape[0]
    start = np.zeros(n + 1, np.int64)
    hmin = min(h[0], min(h[1], h[2]))
    big = np.empty(n, np.bool_)
    rmax = 0.0
    for i in range(n):
        big[i] = 2.0 * rs[i] + skin > hmin
        rmax = max(rmax, rs[i])
    wide = np.empty(3, np.int64)
    for a in range(3):
        wide[a] = int(math.ceil((2.0 * rmax + skin) / h[a]))
    size = 2 * max(wide[0], max(wide[1], wide[2])) + 1
    ax = np.empty(max(size, 3), np.int64)
    ay = np.empty(max(size, 3), np.int64)
    az = np.empty(max(size, 3), np.int64)
    one = np.ones(3, np.int64)
    lo27 = np.empty(27, np.int64)
    hi27 = np.empty(27, np.int64)
    low = np.empty(size**3, np.int64)
    hiw = np.empty(size**3, np.int64)
    cap = nbr.shape[0]
    m = 0
    Lx, Ly, Lz = L[0], L[1], L[2]
    hx, hy, hz = 0.5 * Lx, 0.5 * Ly, 0.5 * Lz
    px, py, pz = per[0], per[1], per[2]
    for cz in range(ncell[2]):
        for cy in range(ncell[1]):
            for cx in range(ncell[0]):
                c = cx + ncell[0] * (cy + ncell[1] * cz)
                if cstart[c] == cstart[c + 1]:
                    continue
                k27 = _stencil(cx, cy, cz, ncell, per, one, cstart, ax, ay, az, lo27, hi27)
                kw = -1
                for i in range(cstart[c], cstart[c + 1]):
                    start[i] = m
                    xi0 = x[i, 0]
                    xi1 = x[i, 1]
                    xi2 = x[i, 2]
                    ri = rs[i] + skin
                    bi = big[i]
                    if bi:
                        kw = _stencil_near(x[i], rs[i] + rmax + skin, (cx, cy, cz), ncell, h,
                                           per, wide, cstart, (ax, ay, az), (low, hiw))
                    nk = kw if bi else k27
                    for t in range(nk):
                        a0 = low[t] if bi else lo27[t]
                        a1 = hiw[t] if bi else hi27[t]
                        if not bi and a0 <= i:
                            a0 = i + 1
                        for j in range(a0, a1):
                            if big[j] and (not bi or j <= i):
                                continue        # listed by the big one (the lower of two)
                            dx = x[j, 0] - xi0
                            dy = x[j, 1] - xi1
                            dz = x[j, 2] - xi2
                            if px:
                                if dx > hx:
                                    dx -= Lx
                                elif dx < -hx:
                                    dx += Lx
                            if py:
                                if dy > hy:
                                    dy -= Ly
                                elif dy < -hy:
                                    dy += Ly
                            if pz:
                                if dz > hz:
                                    dz -= Lz
                                elif dz < -hz:
                                    dz += Lz
                            cut = ri + rs[j]
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if m >= cap:
                                    start[n] = m
                                    return start, -1
                                nbr[m] = j
                                m += 1
    start[n] = m
    return start, m


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def verlet_build(x, rs, L, per, ncell, h, skin, nbr):
    """Half Verlet list: every pair with ``d_ij < rs_i + rs_j + skin`` once, listed with
    one of its two spheres (CSR: the partners of ``i`` are ``nbr[start[i]:start[i+1]]``).

    ``nbr`` is a preallocated int64 array of some capacity; returns ``(start, m)`` with
    ``start`` (N + 1,) the CSR offsets, or ``m = -1`` when ``nbr`` is too small (the
    caller grows it and calls again). Cells ``h`` (3,) of any width (a small sphere's
    pairs are found in the 27 cells around it, a big one's in a wider stencil, see
    :func:`_build_sorted`). Centres not in cell order are sorted into a copy first (the
    driver keeps them sorted).
    """
    n = x.shape[0]
    cstart, order = cell_sort(x, ncell, h)
    ordered = True
    for q in range(n):
        if order[q] != q:
            ordered = False
            break
    if ordered:
        return _build_sorted(x, rs, L, per, ncell, h, cstart, skin, nbr)
    xs = gather_rows(x, order)
    rsort = np.empty(n)
    for q in range(n):
        rsort[q] = rs[order[q]]
    start_s, m = _build_sorted(xs, rsort, L, per, ncell, h, cstart, skin, nbr)
    if m < 0:
        return start_s, m
    # back to the original numbering: sphere order[q]'s partners are the sorted segment q
    start = np.zeros(n + 1, np.int64)
    for q in range(n):
        start[order[q] + 1] = start_s[q + 1] - start_s[q]
    for i in range(n):
        start[i + 1] += start[i]
    out = np.empty(m, np.int64)
    for q in range(n):
        o = start[order[q]]
        for t in range(start_s[q], start_s[q + 1]):
            out[o] = order[nbr[t]]
            o += 1
    nbr[:m] = out
    return start, m
