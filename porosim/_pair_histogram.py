"""Histogram of centre distances below ``r_max`` by a cell list (numba; never all pairs).

Cells are at least ``r_max`` wide, so every pair closer than ``r_max`` lies in the same or
an adjacent cell; each unordered pair is measured once and counted once for each of its
ends that is a reference sphere. An axis with fewer than three cells is one cell (all its spheres are
neighbours), so no cell is visited twice through a periodic wrap; periodic axes use the
minimum image.
"""

from __future__ import annotations

import math

try:  # numba is not a dependency of the bare core: it comes with every kernel plugin
    import numba
except ImportError as exc:  # pragma: no cover - numba is installed with any plugin
    raise ImportError(f"{__name__} compiles its kernel with numba, which is not installed: "
                      "pip install 'porosim[analysis]' (or any plugin that compiles kernels)") from exc
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def _histogram(x, lengths, periodic, ref, r_max, nbins, ncell):
    n = x.shape[0]
    counts = np.zeros(nbins, np.int64)
    key = np.empty(n, np.int64)
    for i in range(n):
        c = np.empty(3, np.int64)
        for a in range(3):
            c[a] = min(max(int(x[i, a] / lengths[a] * ncell[a]), 0), ncell[a] - 1)
        key[i] = (c[2] * ncell[1] + c[1]) * ncell[0] + c[0]
    order = np.argsort(key)
    xs = np.empty((n, 3))
    rs = np.empty(n, np.bool_)
    for m in range(n):  # spheres sorted by cell: each cell's spheres lie contiguous
        xs[m] = x[order[m]]
        rs[m] = ref[order[m]]
    total = ncell[0] * ncell[1] * ncell[2]
    start = np.zeros(total + 1, np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(total):
        start[c + 1] += start[c]
    r2max = r_max * r_max
    scale = nbins / r_max
    half = lengths / 2
    span = np.empty(3, np.int64)
    for a in range(3):
        span[a] = 1 if ncell[a] >= 3 else 0
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for c0 in range(total):
        kx = c0 % ncell[0]
        ky = (c0 // ncell[0]) % ncell[1]
        kz = c0 // (ncell[0] * ncell[1])
        for oz in range(-span[2], span[2] + 1):
            cz = kz + oz
            if pz:
                cz %= ncell[2]
            elif cz < 0 or cz >= ncell[2]:
                continue
            for oy in range(-span[1], span[1] + 1):
                cy = ky + oy
                if py:
                    cy %= ncell[1]
                elif cy < 0 or cy >= ncell[1]:
                    continue
                for ox in range(-span[0], span[0] + 1):
                    cx = kx + ox
                    if px:
                        cx %= ncell[0]
                    elif cx < 0 or cx >= ncell[0]:
                        continue
                    c = (cz * ncell[1] + cy) * ncell[0] + cx
                    for i in range(start[c0], start[c0 + 1]):
                        xi, yi, zi = xs[i, 0], xs[i, 1], xs[i, 2]
                        w = np.int64(rs[i])
                        # each unordered pair once (j > i), counted for each end in ref
                        for j in range(max(start[c], i + 1), start[c + 1]):
                            add = w + np.int64(rs[j])
                            if add == 0:
                                continue
                            dx = xs[j, 0] - xi
                            dy = xs[j, 1] - yi
                            dz = xs[j, 2] - zi
                            if px:
                                if dx > half[0]:
                                    dx -= lengths[0]
                                elif dx < -half[0]:
                                    dx += lengths[0]
                            if py:
                                if dy > half[1]:
                                    dy -= lengths[1]
                                elif dy < -half[1]:
                                    dy += lengths[1]
                            if pz:
                                if dz > half[2]:
                                    dz -= lengths[2]
                                elif dz < -half[2]:
                                    dz += lengths[2]
                            d2 = dx * dx + dy * dy + dz * dz
                            if d2 < r2max:
                                b = int(math.sqrt(d2) * scale)
                                if b < nbins:
                                    counts[b] += add
    return counts


def pair_histogram(x, lengths, periodic, ref, r_max, nbins):
    """Counts (nbins,) of ordered pairs (i in ``ref``, j != i) by distance in [0, r_max).

    ``x`` (N, 3) centres in ``[0, lengths)`` (m); ``periodic`` per axis (minimum image)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    ncell = np.maximum(1, np.floor(lengths / r_max)).astype(np.int64)
    # no more cells than spheres (an empty cell list costs memory and time)
    while np.prod(ncell) > 4 * len(x) + 64:
        ncell = np.maximum(1, ncell // 2)
    ncell = np.where(ncell < 3, 1, ncell)
    return _histogram(x, lengths, np.asarray(periodic, dtype=np.bool_),
                      np.asarray(ref, dtype=np.bool_), float(r_max), int(nbins), ncell)
