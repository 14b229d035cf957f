"""Where a sphere of radius r can sit tangent to three given objects.

Every object is a *constraint row* ``(kind, a, b, c, v)`` on the unknown centre x:

* ``kind = 0`` (sphere): ``|x - (a, b, c)| = v`` -- for a new sphere of radius r touching
  a sphere of centre C and radius R from outside, ``v = R + r``; touching the inside of a
  spherical container of radius R, ``v = R - r``.
* ``kind = 1`` (plane): ``n . x = v`` with ``n = (a, b, c)`` a unit normal -- for a new
  sphere touching the wall ``n . x = d`` from the side ``n`` points to, ``v = d + r``;
  for a centre that must lie on the plane, ``v = d``.

Three rows fix at most two centres. With at least one sphere row the equations reduce to
a line (two planes; sphere rows minus the first sphere row are planes) cut by a sphere:
the solve is in coordinates relative to that sphere's centre, which keeps the
subtraction of squared distances well conditioned. Three plane rows give a point.

A solve either returns centres whose residuals are all within ``atol`` (checked against
the original rows, so round-off in a nearly degenerate case cannot slip through), or a
clean rejection: no solution, never NaN. Rejected are parallel/coincident rows
(collinear sphere centres, parallel planes), parents that cannot be reached (a negative
radicand beyond round-off) and any result whose residual exceeds ``atol``. A radicand
that is negative only by round-off (parents that barely reach) is clamped to zero and
gives the single tangent centre.
"""

from __future__ import annotations

import numba
import numpy as np

SPHERE = 0
PLANE = 1

#: |n_a x n_b|^2 below this: the two reduced planes are parallel (collinear parents).
PARALLEL = 1e-14


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True, forceinline=True, _nrt=False)
def _planes_on_sphere(na0, na1, na2, ha, nb0, nb1, nb2, hb, rho, atol):
    """The line where the planes n_a . x = h_a and n_b . x = h_b meet (x relative to the
    sphere's centre), cut by the sphere of radius ``rho``: (ok, q (3), u (3), t) with the
    points q +- t u; ``ok`` False when the planes are parallel or the line misses the
    sphere by more than ``atol`` (a grazing line within it touches at q)."""
    u0, u1, u2 = _cross(na0, na1, na2, nb0, nb1, nb2)
    uu = u0 * u0 + u1 * u1 + u2 * u2
    if not (uu > PARALLEL):
        return False, 0.0, 0.0, 0.0, u0, u1, u2, 0.0
    a0, a1, a2 = _cross(nb0, nb1, nb2, u0, u1, u2)
    b0, b1, b2 = _cross(u0, u1, u2, na0, na1, na2)
    q0 = (ha * a0 + hb * b0) / uu
    q1 = (ha * a1 + hb * b1) / uu
    q2 = (ha * a2 + hb * b2) / uu
    qq = q0 * q0 + q1 * q1 + q2 * q2
    disc = (rho - np.sqrt(qq)) * (rho + np.sqrt(qq))
    if not (disc >= -2.0 * rho * atol):
        return False, q0, q1, q2, u0, u1, u2, 0.0
    if disc < 0.0:
        disc = 0.0
    return True, q0, q1, q2, u0, u1, u2, np.sqrt(disc / uu)


@numba.njit(cache=True)
def _residual(cons, x0, x1, x2):
    """Largest |residual| of the three rows at x (inf if not finite)."""
    worst = 0.0
    for k in range(3):
        if cons[k, 0] == SPHERE:
            d0 = x0 - cons[k, 1]
            d1 = x1 - cons[k, 2]
            d2 = x2 - cons[k, 3]
            res = abs(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - cons[k, 4])
        else:
            res = abs(cons[k, 1] * x0 + cons[k, 2] * x1 + cons[k, 3] * x2 - cons[k, 4])
        if not (res <= worst):  # also catches NaN
            worst = res
    if not np.isfinite(worst):
        return np.inf
    return worst


@numba.njit(cache=True)
def _solve3(cons, atol, out):
    """Solve three constraint rows (3, 5); write up to two centres to out (2, 3).

    Returns the number of accepted centres (0, 1 or 2).
    """
    first = -1
    for k in range(3):
        if cons[k, 0] == SPHERE:
            first = k
            break
    if first < 0:
        # three planes: Cramer's rule
        n00, n01, n02, h0 = cons[0, 1], cons[0, 2], cons[0, 3], cons[0, 4]
        n10, n11, n12, h1 = cons[1, 1], cons[1, 2], cons[1, 3], cons[1, 4]
        n20, n21, n22, h2 = cons[2, 1], cons[2, 2], cons[2, 3], cons[2, 4]
        c0, c1, c2 = _cross(n10, n11, n12, n20, n21, n22)
        det = n00 * c0 + n01 * c1 + n02 * c2
        if not (abs(det) > 1e-7):
            return 0
        d0, d1, d2 = _cross(n20, n21, n22, n00, n01, n02)
        e0, e1, e2 = _cross(n00, n01, n02, n10, n11, n12)
        x0 = (h0 * c0 + h1 * d0 + h2 * e0) / det
        x1 = (h0 * c1 + h1 * d1 + h2 * e1) / det
        x2 = (h0 * c2 + h1 * d2 + h2 * e2) / det
        if _residual(cons, x0, x1, x2) <= atol:
            out[0, 0] = x0
            out[0, 1] = x1
            out[0, 2] = x2
            return 1
        return 0
    p0 = cons[first, 1]
    p1 = cons[first, 2]
    p2 = cons[first, 3]
    rho = cons[first, 4]
    if not (rho > 0.0):
        return 0
    # the two other rows as planes n . y = h in coordinates y = x - p
    na0 = na1 = na2 = ha = 0.0
    nb0 = nb1 = nb2 = hb = 0.0
    m = 0
    for k in range(3):
        if k == first:
            continue
        if cons[k, 0] == SPHERE:
            d0 = cons[k, 1] - p0
            d1 = cons[k, 2] - p1
            d2 = cons[k, 3] - p2
            dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rk = cons[k, 4]
            if not (dn > 1e-12 * (rho + abs(rk))) or not (rk > 0.0):
                return 0
            # unreachable pair: the two spheres of centres do not meet
            if dn > rho + rk + atol or dn < abs(rho - rk) - atol:
                return 0
            n0, n1, n2 = d0 / dn, d1 / dn, d2 / dn
            h = 0.5 * dn + 0.5 * (rho - rk) * (rho + rk) / dn
        else:
            n0, n1, n2 = cons[k, 1], cons[k, 2], cons[k, 3]
            h = cons[k, 4] - (n0 * p0 + n1 * p1 + n2 * p2)
        if m == 0:
            na0, na1, na2, ha = n0, n1, n2, h
        else:
            nb0, nb1, nb2, hb = n0, n1, n2, h
        m += 1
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
        if _residual(cons, x0, x1, x2) <= atol:
            out[nsol, 0] = x0
            out[nsol, 1] = x1
            out[nsol, 2] = x2
            nsol += 1
    return nsol


@numba.njit(cache=True)
def _solve_many(cons, atol, out, count):
    buf = np.empty((2, 3))
    for m in range(cons.shape[0]):
        k = _solve3(cons[m], atol, buf)
        count[m] = k
        for s in range(k):
            for d in range(3):
                out[m, s, d] = buf[s, d]


def solve(constraints, atol):
    """Vectorised tangency solve.

    Parameters
    ----------
    constraints : array (M, 3, 5)
        M problems of three constraint rows each (see the module docstring).
    atol : float
        Largest residual (m) an accepted centre may have on any row.

    Returns
    -------
    centres : array (M, 2, 3)
        Accepted centres; rows beyond ``count`` are NaN.
    count : array (M,) int
        Number of accepted centres of each problem (0, 1 or 2).

    Examples
    --------
    >>> import numpy as np
    >>> rows = np.array([[[0, 0, 0, 0, 2.0], [0, 2, 0, 0, 2.0], [1, 0, 0, 1, 1.0]]])
    >>> c, k = solve(rows, 1e-12)
    >>> int(k[0]), np.round(c[0, :k[0]], 6).tolist()
    (2, [[1.0, -1.414214, 1.0], [1.0, 1.414214, 1.0]])
    """
    cons = np.ascontiguousarray(constraints, dtype=np.float64)
    if cons.ndim == 2:
        cons = cons[None]
    if cons.ndim != 3 or cons.shape[1:] != (3, 5):
        raise ValueError(f"constraints has shape {cons.shape}: must be (M, 3, 5)")
    atol = float(atol)
    if not atol > 0:
        raise ValueError(f"atol={atol!r} is invalid: must be > 0")
    out = np.full((len(cons), 2, 3), np.nan)
    count = np.zeros(len(cons), np.int64)
    _solve_many(cons, atol, out, count)
    return out, count


def sphere_row(centre, radius, r, inside=False):
    """Row for touching a sphere (centre, radius) by a sphere of radius r (from outside,
    or from inside a spherical container with ``inside=True``)."""
    c = np.asarray(centre, float)
    v = (radius - r) if inside else (radius + r)
    return np.array([SPHERE, c[0], c[1], c[2], v])


def plane_row(normal, offset, r, touching=True):
    """Row for a sphere of radius r touching the wall ``normal . x = offset`` on the side
    the normal points to (``touching=True``), or centred on that plane (``False``)."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    return np.array([PLANE, n[0], n[1], n[2], offset + (r if touching else 0.0)])
