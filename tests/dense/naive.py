"""Slow, obviously-correct NumPy twins of the dense packer's kernels."""

from __future__ import annotations

import itertools

import numpy as np


def pairs_within(x, rs, L, per, skin):
    """All pairs i < j with (minimum-image) distance < rs_i + rs_j + skin, over every
    periodic image: a set of (i, j)."""
    out = set()
    shifts = [(-1, 0, 1) if p else (0,) for p in per]
    for i, j in itertools.combinations(range(len(rs)), 2):
        for s in itertools.product(*shifts):
            d = x[j] + np.asarray(s) * L - x[i]
            if np.sqrt(d @ d) < rs[i] + rs[j] + skin:
                out.add((i, j))
                break
    return out


def forces(x, rs, L, per, wall):
    """Harmonic soft-sphere forces by all pairs and the nearest image, and the walls:
    returns F (N, 3), U, the largest relative overlap and the number of contacts."""
    n = len(rs)
    F = np.zeros((n, 3))
    U = 0.0
    worst = 0.0
    nc = 0
    for i, j in itertools.combinations(range(n), 2):
        d = x[j] - x[i]
        d = np.where(per, d - L * np.round(d / L), d)
        dist = np.sqrt(d @ d)
        dep = rs[i] + rs[j] - dist
        if dep > 0:
            U += 0.5 * dep**2
            nc += 1
            worst = max(worst, dep / (rs[i] + rs[j]))
            f = dep * d / dist
            F[i] -= f
            F[j] += f
    for i in range(n):
        for a in range(3):
            if wall[a]:
                for h, sign in ((x[i, a], 1.0), (L[a] - x[i, a], -1.0)):
                    dep = rs[i] - h
                    if dep > 0:
                        U += 0.5 * dep**2
                        nc += 1
                        worst = max(worst, dep / rs[i])
                        F[i, a] += sign * dep
    return F, U, worst, nc


def plane_forces(x, rs, bidx, bg0, bn, bx0):
    """Forces of linearised boundary planes (no periodic fold: displacements are small)."""
    F = np.zeros_like(x)
    U, worst, nc = 0.0, 0.0, 0
    for k, i in enumerate(bidx):
        dep = bg0[k] + bn[k] @ (x[i] - bx0[k]) + rs[i]
        if dep > 0:
            U += 0.5 * dep**2
            nc += 1
            worst = max(worst, dep / rs[i])
            F[i] -= dep * bn[k]
    return F, U, worst, nc


def fire_step(x, v, F, inv_m, dt, alpha, n_pos, dt_max, ndelay=5, finc=1.1, fdec=0.5,
              alpha0=0.1, falpha=0.99):
    """FIRE 2.0 (Guénolé et al. 2020, Algorithm 2), semi-implicit Euler, in plain numpy:
    returns the new (x, v, dt, alpha, n_pos)."""
    x, v = x.copy(), v.copy()
    P = float(np.sum(F * v))
    if P > 0:
        n_pos += 1
        if n_pos > ndelay:
            dt = min(dt * finc, dt_max)
            alpha *= falpha
    else:
        n_pos = 0
        dt *= fdec
        alpha = alpha0
        x -= 0.5 * dt * v
        v[:] = 0.0
    v = v + dt * F * inv_m[:, None]
    fn = np.linalg.norm(F)
    mix = alpha * np.linalg.norm(v) / fn if fn > 0 else 0.0
    v = (1 - alpha) * v + mix * F
    x = x + dt * v
    return x, v, dt, alpha, n_pos
