"""The attempt loop of a box that skips the attempts certain to fail (lengths in metres).

Once the exclusion map (:class:`~porosim_rsa._levels.LevelMap`) is built, most attempts
land in a voxel of level 0 — within reach of a placed sphere whatever the radius — and
fail. This loop does not draw them. The voxels wholly inside the region where every
sphere of radius ``<= r_core`` fits are the *core*; ``nfree`` of its ``ncore`` voxels are
not at level 0, and a list holds them. For a sphere of radius ``r`` the centres are
uniform in the region ``R_r`` of volume ``V_R``; the core has volume ``V_C``, so an
attempt lands in a blocked core voxel with probability ``p = V_C (ncore - nfree) /
(ncore V_R)``, independently of every other attempt. The number of such attempts before
the first other one is geometric, ``P(G >= g) = p^g``, drawn as ``floor(log(U) / log p)``
from one uniform ``U`` in (0, 1] and added to the attempts and to the consecutive
failures (cut at what is left of the budget: the loop stops exactly where the plain loop
would). The attempt that follows lies, given that it is not one of those, uniformly in
the rest of ``R_r``: in a free core voxel (drawn uniformly from the list, then uniformly
inside it) with probability ``V_C nfree / ncore`` over the rest's volume, else in the
shell ``R_r`` minus the core (six slabs, drawn by volume). It is then tested as in the
plain loop: the voxel's level against the radius's, then the cell lists.

The law of the outcome (which sphere goes where after how many attempts) is that of the
plain loop; the random numbers are used differently, so the packing of a seed is not the
one the plain loop makes. Only the box mode with the radius kept until placed is handled
here (with ``redraw_radius`` the skipped attempts would each draw a radius).

The list is pruned lazily: a voxel that reaches level 0 stays in it until the list holds
more than twice the free voxels, then the list is compacted; a draw of such a voxel is
drawn again (which keeps the draw uniform over the free voxels).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import _kernels as K
from . import _levels as V

#: Most uniforms one attempt can take (geometric, where, 33 list draws, 3 coordinates).
NEED = 40
#: Draws of stale list entries after which the list is compacted on the spot.
PICKS = 32


@numba.njit(cache=True)
def build_free(bm):
    """The free lists of the radius classes from the levels: ``(free, off)``, class ``c``'s
    list ``free[off[c]:off[c + 1]]`` holding the core voxels with level >= ``bm.cls[c]``;
    both counts of each class (``bm.cnt``) set to its length."""
    lev, n, core, cls, cnt = bm.lev, bm.n, bm.core, bm.cls, bm.cnt
    nc = cls.shape[0]
    upto = np.zeros(V.LEVEL_FREE + 1, np.int64)    # classes free at each level
    for q in range(V.LEVEL_FREE + 1):
        for c in range(nc):
            if q >= cls[c]:
                upto[q] = c + 1
    hist = np.zeros(nc + 1, np.int64)             # voxels free for exactly u classes
    for ix in range(core[0, 0], core[1, 0]):
        for iy in range(core[0, 1], core[1, 1]):
            base = (ix * n[1] + iy) * n[2]
            for iz in range(core[0, 2], core[1, 2]):
                hist[upto[lev[base + iz]]] += 1
    cnt[:, :] = 0
    for c in range(nc):                           # free for class c: level >= cls[c]
        cnt[0, c] = hist[c + 1:].sum()
    start = np.zeros(nc + 1, np.int64)
    for c in range(nc):
        start[c + 1] = start[c] + cnt[0, c]
    free = np.empty(max(start[nc], 1), np.int32)
    m = start[:nc].copy()
    for ix in range(core[0, 0], core[1, 0]):
        for iy in range(core[0, 1], core[1, 1]):
            base = (ix * n[1] + iy) * n[2]
            for iz in range(core[0, 2], core[1, 2]):
                for c in range(upto[lev[base + iz]]):
                    free[m[c]] = base + iz
                    m[c] += 1
    for c in range(nc):
        cnt[1, c] = cnt[0, c]
    return free, start


@numba.njit(cache=True)
def _compact(bm, c):
    """Drop the entries of class ``c``'s list that fell below its first level."""
    lev, free, cnt, t = bm.lev, bm.free, bm.cnt, bm.cls[c]
    i0 = bm.start[c]
    m = 0
    for i in range(cnt[1, c]):
        k = free[i0 + i]
        if lev[k] >= t:
            free[i0 + m] = k
            m += 1
    cnt[1, c] = m


@numba.njit(cache=True, inline="always")
def _draw_index(u, m):
    """``floor(u m)`` for u in [0, 1), never m (a product can round up to m)."""
    return min(int(u * m), m - 1)


@numba.njit(cache=True, inline="always")
def _in_shell(c, w, i, m0, m1, c0, c1):
    """Put in ``c`` a point uniform in the box [m0, m1] minus the core box [c0, c1], from
    uniforms ``w[i:i+4]``: the x slabs (full y, z), then the y slabs (core x, full z),
    then the z slabs (core x, y), chosen by volume; along the slab's axis the low and high
    slab by thickness with the same uniform."""
    tx = (c0[0] - m0[0]) + (m1[0] - c1[0])
    ty = (c0[1] - m0[1]) + (m1[1] - c1[1])
    tz = (c0[2] - m0[2]) + (m1[2] - c1[2])
    vx = tx * (m1[1] - m0[1]) * (m1[2] - m0[2])
    vy = (c1[0] - c0[0]) * ty * (m1[2] - m0[2])
    vz = (c1[0] - c0[0]) * (c1[1] - c0[1]) * tz
    v = w[i] * (vx + vy + vz)
    b = 0 if v < vx else (1 if v < vx + vy else 2)
    for a in range(3):
        u = w[i + 1 + a]
        if a == b:
            t = u * ((c0[a] - m0[a]) + (m1[a] - c1[a]))
            low = c0[a] - m0[a]
            x = m0[a] + t if t < low else c1[a] + (t - low)
        elif a < b:
            x = c0[a] + u * (c1[a] - c0[a])
        else:
            x = m0[a] + u * (m1[a] - m0[a])
        c[a] = min(max(x, m0[a]), m1[a])


@numba.njit(cache=True)
def _rsa_skip(state, sph, grid, box, bm, draws, lim):
    """The box-mode attempt loop of :func:`porosim_rsa._kernels._rsa_run` with the
    certain failures skipped (module docstring); ``draws.u`` is read as a flat stream of
    uniforms (``state.ui`` counts single numbers). Needs ``bm.on`` and ``lim.redraw``
    False. Radii above ``bm.r_core`` are tried one plain attempt at a time."""
    st = state[0]
    lo, L, per, pad = box
    radii = draws.radii
    w = draws.u.reshape(draws.u.size)
    nw = w.shape[0]
    lev, core, cnt, s = bm.lev, bm.core, bm.cnt, bm.s
    lev_R = grid.lev_R
    cap = sph.pos.shape[0]
    ncore = (core[1, 0] - core[0, 0]) * (core[1, 1] - core[0, 1]) * (core[1, 2] - core[0, 2])
    m0 = np.empty(3)
    m1 = np.empty(3)
    c0 = np.empty(3)
    c1 = np.empty(3)
    c = np.empty(3)
    VC = 1.0
    for a in range(3):
        if per[a]:
            c0[a] = lo[a]
            c1[a] = lo[a] + L[a]
        else:
            c0[a] = lo[a] + core[0, a] * s[a]
            c1[a] = lo[a] + core[1, a] * s[a]
        VC *= c1[a] - c0[a]
    r_grid = lev_R[0]
    nq = radii.shape[0]
    free, cls, off = bm.free, bm.cls, bm.start
    ncls = cls.shape[0]
    while True:
        r = radii[min(st.ri, nq - 1)]
        code = K.stop_code(st, lim, cap, nq, st.ui + NEED <= nw, r, r_grid, bm.r_lo)
        if code:
            st.code = code
            return
        ell = V.radius_level(r, bm)
        cl = 0                            # the highest class whose levels ell covers
        while cl + 1 < ncls and cls[cl + 1] <= ell:
            cl += 1
        fits = True
        VR = 1.0
        for a in range(3):
            if per[a]:
                m0[a] = lo[a]
                m1[a] = lo[a] + L[a]
                if 2.0 * r > L[a]:        # it would overlap its own periodic image
                    fits = False
            else:
                m0[a] = lo[a] + r + pad[a]
                m1[a] = lo[a] + L[a] - r - pad[a]
                if m1[a] < m0[a]:
                    fits = False
            VR *= m1[a] - m0[a]
        if not fits:
            st.attempts += 1
            K._reject(state, False)
            continue
        k = -1                            # the candidate's voxel, when known
        if r > bm.r_core or ncore == 0:   # a plain attempt
            st.attempts += 1
            for a in range(3):
                x = m0[a] + w[st.ui + a] * (m1[a] - m0[a])
                if per[a] and x >= m1[a]:
                    x = lo[a]
                c[a] = min(x, m1[a])
            st.ui += 3
        else:
            if cnt[1, cl] > 2 * cnt[0, cl] + 64:
                _compact(bm, cl)
            nfree = cnt[0, cl]
            free_vol = VC * nfree / ncore
            rest = free_vol + max(VR - VC, 0.0)     # volume of R_r not blocked in the core
            if rest <= 0.0:                         # every attempt fails
                g = min(lim.max_failures - st.fails, lim.max_attempts - st.attempts)
                st.fails += g
                st.attempts += g
                st.skipped += g
                continue
            q = rest / VR                 # 1 - q: the chance of a blocked core voxel
            if q < 1.0:
                room = min(lim.max_failures - st.fails, lim.max_attempts - st.attempts)
                gf = math.floor(math.log1p(-w[st.ui]) / math.log1p(-q))
                st.ui += 1
                g = room if gf >= room else int(gf)
                st.fails += g
                st.attempts += g
                st.skipped += g
                if g >= room:
                    continue
            st.attempts += 1
            where = w[st.ui] * rest
            st.ui += 1
            if where < free_vol:
                # a free core voxel, uniformly: a list entry, drawn again while it is
                # stale (reached level 0); after PICKS stale ones the list is compacted
                for i in range(PICKS + 1):
                    if i == PICKS:
                        _compact(bm, cl)  # now every entry is free
                    k = free[off[cl] + _draw_index(w[st.ui], cnt[1, cl])]
                    st.ui += 1
                    if lev[k] >= cls[cl]:
                        break
                nz = bm.n[2]
                ny = bm.n[1]
                ixy = k // nz
                cell = (ixy // ny, ixy % ny, k % nz)
                for a in range(3):
                    x = lo[a] + (cell[a] + w[st.ui + a]) * s[a]
                    if per[a] and x >= m1[a]:
                        x = lo[a]
                    c[a] = x
                st.ui += 3
            else:
                _in_shell(c, w, st.ui, m0, m1, c0, c1)
                st.ui += 4
        if k < 0:
            k = K.voxel_of(c[0], c[1], c[2], bm, lo)
        if lev[k] < ell:
            K._reject(state, False)
            continue
        if K._overlaps(c[0], c[1], c[2], r, sph, grid, box):
            K._reject(state, False)
            continue
        V._place(c[0], c[1], c[2], r, state, sph, grid, box, bm)
