"""Building the total domain from unit bricks (Sections 2.2 and 3).

Method 1 reflects: brick ``k`` along an axis is the unit brick mirrored about the plane
between bricks ``k - 1`` and ``k`` when k is odd, so a sphere touching a brick face meets
its own mirror image across it. Method 2 translates: the periodic unit brick is copied.
Sphere ``s`` of brick ``(i, j, k)`` is number ``s + N * (i + m * (j + n * k))``: the
first N spheres are the unit brick (x fastest, as the paper builds rows, then layers).
"""

from __future__ import annotations

import numpy as np


def brick_indices(bricks):
    m, n, p = bricks
    k, j, i = np.meshgrid(np.arange(p), np.arange(n), np.arange(m), indexing="ij")
    return np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)


def reflect(positions, lengths, bricks):
    """Mirror tiling of a unit brick [0, lengths]: (positions, brick index per sphere)."""
    lengths = np.asarray(lengths, float)
    if tuple(bricks) == (1, 1, 1):          # the unit brick alone: brick 0 is a shift by 0
        return positions + 0.0, np.zeros((len(positions), 3), np.int64)
    idx = brick_indices(bricks)
    out = np.empty((len(idx), len(positions), 3))
    for b, ijk in enumerate(idx):
        odd = (ijk % 2) == 1
        # even: shift; odd: mirror inside the brick, then shift
        local = np.where(odd, lengths - positions, positions)
        out[b] = local + ijk * lengths
    return out.reshape(-1, 3), np.repeat(idx, len(positions), axis=0)


def translate(positions, lengths, bricks):
    """Plain copies of a unit brick [0, lengths): (positions, brick index per sphere)."""
    lengths = np.asarray(lengths, float)
    idx = brick_indices(bricks)
    out = positions[None, :, :] + (idx * lengths)[:, None, :]
    return out.reshape(-1, 3), np.repeat(idx, len(positions), axis=0)
