"""Filling a curved face of a domain known only by its signed distance.

A new sphere of radius r touching front sphere i and one parent (a sphere or a wall) has
its centre on a circle: the intersection of ``|x - c_i| = r_i + r`` with the parent's
offset surface. On that circle it touches the curved face where ``g = sd(x) + r`` changes
sign. ``g`` is sampled at ``ANGLES`` points per circle, every sign change is bracketed and
refined (all brackets at once, one signed-distance call per step), and the end of each
bracket on the inside (``sd <= -r``) is kept: the sphere is inside and its gap to the
boundary is below the bracket width (Illinois false position, to 1e-9 r̄).
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernels as K

ANGLES = 32
BISECT = 34
ROOT_STEPS = 16


def face_area(domain, face, rng, n=200_000):
    """The face's area (m2): ``domain.face_area(face)`` where the domain knows it, else a
    Monte Carlo estimate (inside points within a thin shell of the face, divided by its
    width)."""
    exact = domain.face_area(face)
    if exact is not None:
        return float(exact)
    lo, hi = domain.bounds
    h = 0.02 * float(np.min(hi - lo))
    pts = lo + rng.random((n, 3)) * (hi - lo)
    inside = domain.signed_distance(pts) <= 0
    shell = inside & (domain.face_distance(face, pts) <= h)
    return float(np.prod(hi - lo) * shell.mean() / h)


def _circles(eng, i, r, lpos, lrad, lidx, nloc):
    """Centre, axis and radius of the circles of centres touching sphere i and a parent:
    the local spheres in the order of ``_kernels._parents`` (nearer surface, then smaller
    index, then smaller centre), so the circles' order does not depend on the cell list's
    layout, then the walls."""
    xi, ri = eng.pos[i], eng.rad[i]
    rho = ri + r
    q, e, h = [], [], []
    p = lpos[:nloc]
    key = np.linalg.norm(p - xi, axis=1) - lrad[:nloc]
    for m in np.lexsort((p[:, 2], p[:, 1], p[:, 0], lidx[:nloc], key)):
        d = lpos[m] - xi
        dn = float(np.linalg.norm(d))
        gap = dn - ri - lrad[m]
        if gap > eng.delta or gap > 2 * r or dn == 0.0:
            continue
        ra = lrad[m] + r
        if dn > rho + ra or dn < abs(rho - ra):
            continue
        a = (rho * rho - ra * ra + dn * dn) / (2 * dn)
        q.append(xi + a * d / dn)
        e.append(d / dn)
        h.append(math.sqrt(max(rho * rho - a * a, 0.0)))
    for w in eng.walls:
        gap = w[:3] @ xi - w[3] - ri
        if gap > eng.delta or gap > 2 * r:
            continue
        t = (w[3] + r + eng.margin) - w[:3] @ xi
        if abs(t) > rho:
            continue
        q.append(xi + t * w[:3])
        e.append(w[:3].copy())
        h.append(math.sqrt(rho * rho - t * t))
    return np.array(q).reshape(-1, 3), np.array(e).reshape(-1, 3), np.array(h)


def attempt_curved(eng, domain, i, r, rng, face=None, ctol=np.inf):
    """Free centres (k, 3) of a sphere r touching sphere i, a parent and the boundary."""
    reach = eng.rad[i] + 2 * r + eng.rmax + eng.ovl
    while True:
        nloc = K._gather(eng.pos[i], reach, i, eng.spheres(), eng.local)
        if nloc >= 0:
            break
        eng._lbuf *= 2
        eng._alloc_local()
    q, e, h = _circles(eng, i, r, eng.lpos, eng.lrad, eng.lidx, nloc)
    if len(q) == 0:
        return np.zeros((0, 3))
    # orthonormal frame of each circle's plane
    t = np.where(np.abs(e[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(e, t)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(e, u)
    th = np.linspace(0, 2 * math.pi, ANGLES, endpoint=False) + rng.random() * 2 * math.pi / ANGLES

    def point(k, ang):
        return q[k] + h[k][..., None] * (np.cos(ang)[..., None] * u[k] + np.sin(ang)[..., None] * v[k])

    kk = np.repeat(np.arange(len(q)), ANGLES)
    aa = np.tile(th, len(q))
    g = (domain.signed_distance(point(kk, aa)) + r).reshape(len(q), ANGLES)
    g1 = np.roll(g, -1, axis=1)
    bk, bj = np.nonzero((g <= 0) != (g1 <= 0))
    if len(bk) == 0:
        return np.zeros((0, 3))
    step = 2 * math.pi / ANGLES
    gin = np.where(g[bk, bj] <= 0, g[bk, bj], g1[bk, bj])
    gout = np.where(g[bk, bj] <= 0, g1[bk, bj], g[bk, bj])
    a_in = th[bj] + np.where(g[bk, bj] <= 0, 0.0, step)       # inside end, g <= 0
    a_out = th[bj] + np.where(g[bk, bj] <= 0, step, 0.0)      # outside end, g > 0
    # Illinois (false position that halves the stale end): superlinear, keeps the bracket
    side = np.zeros(len(bk), np.int8)
    for _ in range(ROOT_STEPS):
        den = gout - gin
        mid = np.where(den > 0, a_in - gin * (a_out - a_in) / np.where(den > 0, den, 1.0),
                       0.5 * (a_in + a_out))
        gm = domain.signed_distance(point(bk, mid)) + r
        ok = gm <= 0
        gin_new = np.where(ok, gm, np.where(side == -1, 0.5 * gin, gin))
        gout_new = np.where(ok, np.where(side == 1, 0.5 * gout, gout), gm)
        a_in = np.where(ok, mid, a_in)
        a_out = np.where(ok, a_out, mid)
        side = np.where(ok, 1, -1).astype(np.int8)
        gin, gout = gin_new, gout_new
        if np.all(np.abs(a_out - a_in) * h[bk] <= 1e-9 * eng.rbar):
            break
    cands = point(bk, a_in)
    cands = cands[domain.contains(cands, np.full(len(cands), r))]
    if face is not None and len(cands):
        # on the face: within the contact tolerance of it (a root at a kink may not be)
        cands = cands[domain.face_distance(face, cands) - r <= ctol]
    order = rng.permutation(len(cands))
    out = [cands[k] for k in order if eng.is_free(cands[k], r)]
    return np.array(out).reshape(-1, 3)


def fill_curved_face(eng, domain, face, *, goal, area, draw, rng, rbar, ctol, patience,
                     stage, face_code, tries=8):
    """Grow spheres touching a curved face from the spheres near it; returns (coverage
    fraction, stage report)."""
    x, rr = eng.pos[:eng.n], eng.rad[:eng.n]
    gap = domain.face_distance(face, x) - rr
    covered = float(np.sum(math.pi * rr[gap <= ctol] ** 2))
    front = list(np.flatnonzero(gap <= 2 * rbar + eng.delta).tolist())
    if not covered:
        # nothing touches the face yet (the spheres near it, if any, may have no room to
        # grow onto it, e.g. a corner seed by a concave face): seed two spheres on it
        seeds = seed_face(eng, domain, face, rbar, rng)
        stage.extend([face_code] * len(seeds))
        covered += math.pi * rbar ** 2 * len(seeds)
        front += seeds
    placed = discarded = failures = 0
    reason = "goal"
    while covered < goal * area:
        if not front:
            reason = "front exhausted"
            break
        r = draw()
        ok = False
        for k in rng.permutation(len(front))[:tries]:
            c = attempt_curved(eng, domain, front[k], r, rng, face=face, ctol=ctol)
            if len(c):
                j = eng.add(c[0], r)
                stage.append(face_code)
                front.append(j)
                covered += math.pi * r * r
                ok = True
                break
        if ok:
            placed += 1
            failures = 0
        else:
            discarded += 1
            failures += 1
            if failures >= patience:
                reason = "no further sphere fits"
                break
    return covered / area, {"placed": placed, "discarded": discarded, "deferred": 0, "stop": reason}


def _grad(domain, x, h):
    e = np.eye(3) * h
    pts = np.concatenate([x + e, x - e])
    sd = domain.signed_distance(pts)
    g = (sd[:3] - sd[3:]) / (2 * h)
    n = np.linalg.norm(g)
    return g / n if n > 0 else None


def _bisect_inside(f, a_in, a_out, steps=BISECT):
    """Shrink [a_in, a_out] around the sign change of f, f(a_in) <= 0; return a_in."""
    for _ in range(steps):
        mid = 0.5 * (a_in + a_out)
        if f(mid) <= 0:
            a_in = mid
        else:
            a_out = mid
    return a_in


def seed_face(eng, domain, face, rbar, rng, tries=200):
    """Two touching mean-radius spheres touching ``face`` (by the signed distance), so a
    face with no sphere near it can grow; returns their indices (empty if none fit)."""
    lo, hi = domain.bounds
    pts = lo + rng.random((20000, 3)) * (hi - lo)
    sd = domain.signed_distance(pts)
    fd = domain.face_distance(face, pts)
    ok = (sd <= -1.5 * rbar) & (sd >= -4 * rbar) & (fd <= -sd + 1e-3 * rbar)
    cand = pts[ok]
    h = 1e-3 * rbar
    r = rbar

    def g(x):
        return float(domain.signed_distance(x[None])[0]) + r

    for p in cand[rng.permutation(len(cand))[:tries]]:
        n = _grad(domain, p, h)
        if n is None:
            continue
        depth = -float(domain.signed_distance(p[None])[0])
        t1 = _bisect_inside(lambda t: g(p + t * n), 0.0, depth - r + 0.5 * r)
        x1 = p + t1 * n
        if not (domain.contains(x1[None], [r])[0] and eng.is_free(x1, r)):
            continue
        t = np.cross(n, rng.normal(size=3))
        if np.linalg.norm(t) == 0:
            continue
        t /= np.linalg.norm(t)

        def at(phi, x1=x1, t=t, n=n):
            return x1 + 2 * r * (math.cos(phi) * t - math.sin(phi) * n)

        if g(at(0.0)) <= 0:
            x2 = at(0.0)
        elif g(at(0.5 * math.pi)) <= 0:
            x2 = at(_bisect_inside(lambda f: g(at(f)), 0.5 * math.pi, 0.0))
        else:
            continue
        if not (domain.contains(x2[None], [r])[0] and eng.is_free(x2, r)):
            continue
        i = eng.add(x1, r)
        if eng.is_free(x2, r) and np.linalg.norm(x2 - x1) >= 2 * r - eng.ovl:
            return [i, eng.add(x2, r)]
        return [i]
    return []
