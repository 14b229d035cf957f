"""Pairs of spheres closer than a gap, from a k-d tree (never all pairs).

Periodic axes use the minimum-image convention. Gaps are surface-to-surface distances (m):
``|c_i - c_j| - r_i - r_j``, negative for overlapping spheres.
"""

from __future__ import annotations

import numpy as np


def minimum_image(delta: np.ndarray, lengths: np.ndarray, periodic: tuple[bool, ...]) -> np.ndarray:
    """Displacements ``delta`` (N, 3) folded to their nearest periodic image."""
    delta = delta.copy()
    for axis, wraps in enumerate(periodic):
        if wraps:
            delta[:, axis] -= lengths[axis] * np.round(delta[:, axis] / lengths[axis])
    return delta


def close_pairs(positions: np.ndarray, radii: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                periodic: tuple[bool, ...], max_gap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs ``i < j`` with gap <= ``max_gap``: arrays ``(i, j, gap)``, sorted by (i, j).

    The candidate search radius is ``2 r_max + max_gap``. The tree is built unbalanced
    (median-free splits): about twice as fast to build, and queried as fast.
    """
    from scipy.spatial import cKDTree  # on first use: ``import porosim`` stays fast
    n = len(radii)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if n < 2:
        return empty
    lengths = hi - lo
    shifted = positions - lo
    reach = 2 * radii.max() + max_gap
    if any(periodic):
        # non-periodic axes get a box so wide that nothing wraps around them
        shifted = shifted.copy()
        box = np.empty(3)
        for axis, wraps in enumerate(periodic):
            if wraps:
                shifted[:, axis] = np.mod(shifted[:, axis], lengths[axis])
                box[axis] = lengths[axis]
            else:
                shifted[:, axis] -= shifted[:, axis].min()
                box[axis] = 2 * shifted[:, axis].max() + 4 * abs(reach) + lengths[axis]
        # cKDTree wants data in [0, boxsize)
        shifted = np.minimum(shifted, np.nextafter(box, 0))
        tree = cKDTree(shifted, boxsize=box, balanced_tree=False)
    else:
        tree = cKDTree(shifted, balanced_tree=False)
    pairs = tree.query_pairs(r=max(reach, 0.0), output_type="ndarray")
    if len(pairs) == 0:
        return empty
    return pair_gaps(pairs[:, 0], pairs[:, 1], positions, radii, lengths, periodic, max_gap)


def pair_gaps(i, j, positions, radii, lengths, periodic, max_gap):
    """Candidate pairs ``(i, j)`` to ``(i, j, gap)``: ordered ``i < j``, the surface gap
    (m, by the minimum image on periodic axes), only gaps <= ``max_gap``, sorted by (i, j)."""
    i, j = np.asarray(i, np.int64), np.asarray(j, np.int64)
    i, j = np.minimum(i, j), np.maximum(i, j)
    delta = minimum_image(positions[j] - positions[i], lengths, periodic)
    gap = np.sqrt(np.einsum("ij,ij->i", delta, delta)) - radii[i] - radii[j]
    keep = gap <= max_gap
    i, j, gap = i[keep], j[keep], gap[keep]
    order = np.lexsort((j, i))
    return i[order], j[order], gap[order]
