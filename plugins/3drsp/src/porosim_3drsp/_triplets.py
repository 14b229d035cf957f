"""The tangency solves of one placement attempt, with each parent's part done once.

Every triplet of an attempt shares its first row, the front sphere i (``|x - x_i| =
r_i + r``), so ``tangency._solve3`` on the rows (i, a, b) first turns a and b into planes
``n . y = h`` in coordinates ``y = x - x_i`` (a sphere row by subtracting the squared
distances, a plane row by shifting its offset) and then cuts the line of the two planes
with the sphere of radius ``r_i + r``. Here the plane of each parent is computed once per
attempt (:func:`_reduce`) instead of once per triplet, and :func:`_cut` does the rest of
``_solve3`` for a pair of them, with the same arithmetic in the same order, so the
centres and the accept/reject decisions are ``_solve3``'s bit for bit (tested in
``tests/3drsp/test_kernels.py``). :func:`_too_far` rejects a pair of sphere rows that
no centre can touch within the tolerance before solving.

Tables (one row per parent, filled by the attempt): ``rows`` (m, 5) the constraint rows
(see ``tangency``), ``planes`` (m, 4) the reduced plane ``(n, h)``, ``ok`` (m,) whether
the row reduced (False: no triplet containing it has a solution). Lengths in metres.
"""

from __future__ import annotations

import numba
import numpy as np

from .tangency import SPHERE, _planes_on_sphere


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _reduce(rows, k, p0, p1, p2, rho, atol, planes):
    """Row k as the plane ``n . (x - p) = h`` into ``planes[k]``; False when ``_solve3``
    would reject every triplet of the first row (p, rho) and row k (coincident or
    unreachable spheres)."""
    if rows[k, 0] == SPHERE:
        d0 = rows[k, 1] - p0
        d1 = rows[k, 2] - p1
        d2 = rows[k, 3] - p2
        dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        rk = rows[k, 4]
        if not (dn > 1e-12 * (rho + abs(rk))) or not (rk > 0.0):
            return False
        if dn > rho + rk + atol or dn < abs(rho - rk) - atol:
            return False
        planes[k, 0] = d0 / dn
        planes[k, 1] = d1 / dn
        planes[k, 2] = d2 / dn
        planes[k, 3] = 0.5 * dn + 0.5 * (rho - rk) * (rho + rk) / dn
    else:
        n0, n1, n2 = rows[k, 1], rows[k, 2], rows[k, 3]
        planes[k, 0] = n0
        planes[k, 1] = n1
        planes[k, 2] = n2
        planes[k, 3] = rows[k, 4] - (n0 * p0 + n1 * p1 + n2 * p2)
    return True


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _too_far(rows, a, b, atol):
    """Whether sphere rows a and b are too far apart for any centre to lie within ``atol``
    of both (centre distance above the sum of their radii plus 4 atol: by the triangle
    inequality every accepted centre has it below the sum plus 2 atol)."""
    if rows[a, 0] != SPHERE or rows[b, 0] != SPHERE:
        return False
    d0 = rows[a, 1] - rows[b, 1]
    d1 = rows[a, 2] - rows[b, 2]
    d2 = rows[a, 3] - rows[b, 3]
    s = rows[a, 4] + rows[b, 4] + 4.0 * atol
    return d0 * d0 + d1 * d1 + d2 * d2 > s * s


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _row_residual(rows, k, x0, x1, x2):
    if rows[k, 0] == SPHERE:
        d0 = x0 - rows[k, 1]
        d1 = x1 - rows[k, 2]
        d2 = x2 - rows[k, 3]
        return abs(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - rows[k, 4])
    return abs(rows[k, 1] * x0 + rows[k, 2] * x1 + rows[k, 3] * x2 - rows[k, 4])


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _residual(rows, f, a, b, x0, x1, x2):
    """``tangency._residual`` of the rows (f, a, b) at x (the same running maximum)."""
    worst = 0.0
    for k in (f, a, b):
        res = _row_residual(rows, k, x0, x1, x2)
        if not (res <= worst):  # also catches NaN
            worst = res
    if not np.isfinite(worst):
        return np.inf
    return worst


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _cut(rows, planes, f, a, b, atol, out):
    """``tangency._solve3`` of the rows (f, a, b), f the first (sphere) row, from the
    reduced planes of a and b; up to two centres into out (2, 3). Returns their number."""
    p0 = rows[f, 1]
    p1 = rows[f, 2]
    p2 = rows[f, 3]
    rho = rows[f, 4]
    na0, na1, na2, ha = planes[a, 0], planes[a, 1], planes[a, 2], planes[a, 3]
    nb0, nb1, nb2, hb = planes[b, 0], planes[b, 1], planes[b, 2], planes[b, 3]
    ok, q0, q1, q2, u0, u1, u2, t = _planes_on_sphere(na0, na1, na2, ha, nb0, nb1, nb2, hb,
                                                      rho, atol)
    if not ok:
        return 0
    nsol = 0
    for sgn in (1.0, -1.0):
        if sgn < 0.0 and t == 0.0:
            break
        x0 = p0 + q0 + sgn * t * u0
        x1 = p1 + q1 + sgn * t * u1
        x2 = p2 + q2 + sgn * t * u2
        if _residual(rows, f, a, b, x0, x1, x2) <= atol:
            out[nsol, 0] = x0
            out[nsol, 1] = x1
            out[nsol, 2] = x2
            nsol += 1
    return nsol
