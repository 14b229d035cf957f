"""Numba kernels of the dense packer: soft-sphere forces and FIRE (the neighbour lists are
in :mod:`._lists`, re-exported here).

Plain arrays in, preallocated arrays out; lengths in units of the mean diameter (the
driver scales). Positions live in the box ``[0, L)`` (periodic axes are wrapped at every
list build; on other axes a sphere may stray a little outside before the walls push it
back). Pair displacements use the minimum image on periodic axes.

Energy (harmonic soft spheres, O'Hern et al. 2003, Phys. Rev. E 68, 011306, eq. 1 with
alpha = 2 and a uniform contact stiffness)::

    U = 1/2 sum_{i<j} max(0, s_i + s_j - d_ij)^2 + 1/2 sum_i sum_walls max(0, s_i - h_iw)^2

with ``s_i`` the (scaled) radii, ``d_ij`` the centre distance and ``h_iw`` the distance of
centre ``i`` to a wall plane. Forces are ``-dU/dx``. Minimisation is FIRE (Bitzek et al.
2006, Phys. Rev. Lett. 97, 170201) in the semi-implicit Euler form of FIRE 2.0 (Guénolé
et al. 2020, Comput. Mater. Sci. 175, 109584, Algorithm 2).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba as nb
import numpy as np

from ._lists import cell_sort, gather_rows, verlet_build, wrap_into  # noqa: F401 (re-exported)

# the records the kernels take (numba types a namedtuple of arrays and scalars statically)
Cell = namedtuple("Cell", "L per wall")                  # box lengths, periodic and wall axes
Planes = namedtuple("Planes", "idx g0 normal x0")        # tangent planes of a generic boundary
Motion = namedtuple("Motion", "x v F inv_m")             # FIRE's positions, velocities, forces
Verlet = namedtuple("Verlet", "start nbr xref budget2")  # half list, its reference positions
Fire = namedtuple("Fire", "state counter dt_max")        # FIRE's adaptive state

# status codes of _relax
CONVERGED = 0   # every relative overlap below the tolerance
JAMMED = 1      # forces balanced while overlaps remain (a jammed, mechanically stable state)
REBUILD = 2     # the two largest displacements add up to the skin: rebuild the Verlet list
MAX_ITER = 3    # iteration budget of the call used up

#: Floating-point licences of the force kernel: reassociation, contraction and
#: reciprocals, never "no NaN / no inf" (measured: 10^4 spheres at 0.70, 0.56 -> 0.49 ms)
FAST = {"reassoc", "contract", "arcp", "nsz", "afn"}

# FIRE parameters (Bitzek et al. 2006; Guénolé et al. 2020, Table 1)
FIRE_NDELAY = 5
FIRE_FINC = 1.1
FIRE_FDEC = 0.5
FIRE_ALPHA0 = 0.1
FIRE_FALPHA = 0.99


@nb.njit(cache=True, inline="always")
def _delta(xi, xj, L, per, a):
    """Minimum image of ``xj - xi`` along axis ``a``; centres lie within half a skin of
    ``[0, L)``, so one fold is enough (cheaper than rounding)."""
    d = xj - xi
    if per[a]:
        h = 0.5 * L[a]
        if d > h:
            d -= L[a]
        elif d < -h:
            d += L[a]
    return d

@nb.njit(cache=True, error_model="numpy", boundscheck=False, fastmath=FAST)
def forces(x, v, rs, start, nbr, cell, planes, F, stats):
    """Harmonic soft-sphere forces into ``F`` (N, 3) (overwritten).

    ``cell`` is a :data:`Cell`, ``planes`` :data:`Planes` (``idx, g0, normal, x0``:
    ``bidx, bg0, bn, bx0`` below). ``wall[a]`` puts plane walls at 0 and ``L[a]`` on axis ``a``. A generic boundary is
    given by its tangent planes near the spheres ``bidx``: the signed distance of sphere
    ``bidx[k]`` is taken as ``bg0[k] + bn[k] . (x - bx0[k])`` (its value and unit
    gradient at ``bx0[k]``; the driver refreshes them). ``stats`` (6,) gets
    ``U`` (energy), the largest relative overlap (pair depth / (rs_i + rs_j), wall depth /
    rs_i), the sum of squared contact forces, the number of contacts, the sum of
    squared net forces and FIRE's power ``P = F . v`` with the velocities ``v``.
    """
    L, per, wall = cell
    bidx, bg0, bn, bx0 = planes
    n = x.shape[0]
    U = 0.0
    Uw = 0.0
    worst = 0.0
    nc = 0
    f2 = 0.0
    P = 0.0
    Lx, Ly, Lz = L[0], L[1], L[2]
    hx, hy, hz = 0.5 * Lx, 0.5 * Ly, 0.5 * Lz
    px, py, pz = per[0], per[1], per[2]
    walls = wall[0] or wall[1] or wall[2]
    F[:, :] = 0.0
    for i in range(n):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = rs[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for q in range(start[i], start[i + 1]):
            j = nbr[q]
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
            # branch-free on contact / no contact (about half the listed pairs touch: a
            # branch would be mispredicted often); zero force for pairs that do not touch
            sig = ri + rs[j]
            d2 = dx * dx + dy * dy + dz * dz
            d = math.sqrt(d2)
            dep = max(sig - d, 0.0)
            U += 0.5 * dep * dep
            nc += dep > 0.0
            worst = max(worst, dep / sig)
            f = dep / max(d, 1e-300)
            ex = f * dx
            ey = f * dy
            ez = f * dz
            # coincident centres: push apart along x, deterministically (a select, no branch)
            ex = dep if d2 == 0.0 else ex
            fx -= ex
            fy -= ey
            fz -= ez
            F[j, 0] += ex
            F[j, 1] += ey
            F[j, 2] += ez
        if walls:
            for a in range(3):
                if wall[a]:
                    fa = 0.0
                    dep = ri - x[i, a]
                    if dep > 0.0:
                        Uw += 0.5 * dep * dep
                        fa += dep
                        nc += 1
                        if dep > worst * ri:
                            worst = dep / ri
                    dep = ri - (L[a] - x[i, a])
                    if dep > 0.0:
                        Uw += 0.5 * dep * dep
                        fa -= dep
                        nc += 1
                        if dep > worst * ri:
                            worst = dep / ri
                    if a == 0:
                        fx += fa
                    elif a == 1:
                        fy += fa
                    else:
                        fz += fa
        F[i, 0] += fx
        F[i, 1] += fy
        F[i, 2] += fz
    fc2 = 2.0 * U + 2.0 * Uw
    U += Uw
    for k in range(bidx.shape[0]):
        i = bidx[k]
        g = bg0[k]
        for a in range(3):
            g += bn[k, a] * _delta(bx0[k, a], x[i, a], L, per, a)
        dep = g + rs[i]
        if dep > 0.0:
            U += 0.5 * dep * dep
            fc2 += dep * dep
            nc += 1
            for a in range(3):
                F[i, a] -= dep * bn[k, a]
            if dep > worst * rs[i]:
                worst = dep / rs[i]
    stats[0] = U
    stats[1] = worst
    stats[2] = fc2
    stats[3] = nc
    # (a big sphere's list holds partners of lower index too: F[i] is final only here)
    for i in range(n):
        f2 += F[i, 0] * F[i, 0] + F[i, 1] * F[i, 1] + F[i, 2] * F[i, 2]
        P += F[i, 0] * v[i, 0] + F[i, 1] * v[i, 1] + F[i, 2] * v[i, 2]
    stats[4] = f2
    stats[5] = P


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def fire_step(x, v, F, inv_m, fire, fire_n, dt_max):
    """One FIRE 2.0 step (Guénolé et al. 2020, Algorithm 2) with forces ``F`` at ``x``.

    ``fire`` (2,) holds ``dt, alpha`` and ``fire_n`` (1,) the count of steps since the
    power ``P = F . v`` was last negative; all three are updated in place. (The relaxation
    loop calls :func:`fire_move` with ``P`` and ``|F|^2`` from :func:`forces`.)
    """
    P = 0.0
    f2 = 0.0
    for i in range(x.shape[0]):
        for a in range(3):
            P += F[i, a] * v[i, a]
            f2 += F[i, a] * F[i, a]
    fire_move(x, v, F, inv_m, fire, fire_n, dt_max, P, f2, x.copy(),
              np.ones(3), np.zeros(3, np.bool_))


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def fire_move(x, v, F, inv_m, fire, fire_n, dt_max, P, f2, xref, L, per):
    """:func:`fire_step` given the power ``P`` and ``f2 = |F|^2``; returns
    ``((d1 + d2) / 2)^2`` with ``d1 >= d2`` the two largest displacements (minimum image)
    of the new ``x`` since ``xref``: no pair has closed in by more than ``d1 + d2``, so the
    Verlet list of skin ``b`` holds while this is below ``(b / 2)^2``."""
    n = x.shape[0]
    dt = fire[0]
    alpha = fire[1]
    if P > 0.0:
        fire_n[0] += 1
        if fire_n[0] > FIRE_NDELAY:
            dt = min(dt * FIRE_FINC, dt_max)
            alpha *= FIRE_FALPHA
    else:
        fire_n[0] = 0
        dt *= FIRE_FDEC
        alpha = FIRE_ALPHA0
    back = P <= 0.0
    v2 = 0.0
    for i in range(n):
        for a in range(3):
            if back:            # correction of the overshoot: half a step back
                x[i, a] -= 0.5 * dt * v[i, a]
                v[i, a] = 0.0
            v[i, a] += dt * F[i, a] * inv_m[i]
            v2 += v[i, a] * v[i, a]
    mix = alpha * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
    first = 0.0
    second = 0.0
    for i in range(n):
        d2 = 0.0
        for a in range(3):
            v[i, a] = (1.0 - alpha) * v[i, a] + mix * F[i, a]
            x[i, a] += dt * v[i, a]
            d = x[i, a] - xref[i, a]
            if per[a]:
                if d > 0.5 * L[a]:
                    d -= L[a]
                elif d < -0.5 * L[a]:
                    d += L[a]
            d2 += d * d
        if d2 > second:
            if d2 > first:
                second = first
                first = d2
            else:
                second = d2
    fire[0] = dt
    fire[1] = alpha
    half = 0.5 * (math.sqrt(first) + math.sqrt(second))
    return half * half


@nb.njit(cache=True, error_model="numpy", boundscheck=False)
def relax(motion, rs, verlet, cell, planes, fire, max_iter, tol, jam_ratio, stats):
    """FIRE iterations until converged, jammed, the list needs rebuilding or ``max_iter``.

    ``tol`` bounds the largest relative overlap of a converged state. Jammed: the rms net
    force is below ``jam_ratio`` times the rms contact force (a mechanically balanced
    state with overlaps). ``budget2`` bounds ``((d1 + d2) / 2)^2`` (the two largest
    displacements since ``xref``, see :func:`fire_move`) before the Verlet list is stale. Returns ``(status, iterations)``; ``stats`` as in
    :func:`forces`, at the last ``x`` checked. The records: :data:`Motion`,
    :data:`Verlet`, :data:`Cell`, :data:`Planes`, :data:`Fire`.
    """
    x, v, F, inv_m = motion
    start, nbr, xref, budget2 = verlet
    L, per, _ = cell
    fire_state, fire_n, dt_max = fire
    n = x.shape[0]
    for it in range(max_iter + 1):
        forces(x, v, rs, start, nbr, cell, planes, F, stats)
        if stats[1] < tol:
            return CONVERGED, it
        if stats[3] > 0 and stats[4] / n < jam_ratio * jam_ratio * stats[2] / stats[3]:
            return JAMMED, it
        if it == max_iter:
            break
        if fire_move(x, v, F, inv_m, fire_state, fire_n, dt_max, stats[5], stats[4],
                     xref, L, per) > budget2:
            return REBUILD, it + 1
    return MAX_ITER, max_iter
