"""Close pairs of many spheres with a numba cell list: the fast path of
:meth:`porosim.Packing.contact_pairs`, used when numba is installed (the ``analysis`` extra,
and every compiled plugin, bring it) and the bed is large.

Cells at least ``2 r_max + max_gap`` wide; each cell is compared with itself and 13 of its
26 neighbours (a half stencil), so every pair is seen once. The kernel only proposes
candidates (centre distance within the reach, with a relative slack of 1e-9); the gaps are
then computed and filtered with numpy exactly as :func:`porosim.neighbors.close_pairs`
computes them, so both give the same pairs and the same gaps. Imported on first use:
``import porosim`` never imports numba.
"""

from __future__ import annotations

import numpy as np

from .neighbors import pair_gaps

__all__ = ["cell_pairs", "MIN_SPHERES"]

#: Below this many spheres the k-d tree is as fast (and needs no compiled kernel).
MIN_SPHERES = 20_000
#: At most this many cells per sphere (cells grow beyond the reach in sparse beds).
CELLS_PER_SPHERE = 2.0

_kernel = None


def _compile():
    global _kernel
    if _kernel is None:
        from numba import njit

        @njit(cache=True, boundscheck=False, error_model="numpy")
        def candidates(x, nc, length, per, reach2, out_i, out_j):
            """Pairs (i, j) in the same or neighbouring cells with |x_j - x_i|^2 <= reach2
            (minimum image on periodic axes); returns their count (> len(out_i): too many,
            nothing beyond the capacity written)."""
            n = x.shape[0]
            ncell = nc[0] * nc[1] * nc[2]
            cell = np.empty(n, np.int64)
            for p in range(n):
                c = 0
                for a in range(3):
                    k = int(np.floor(x[p, a] / length[a] * nc[a]))
                    if k < 0:
                        k = 0
                    elif k >= nc[a]:
                        k = nc[a] - 1
                    c = c * nc[a] + k
                cell[p] = c
            start = np.zeros(ncell + 1, np.int64)
            for p in range(n):
                start[cell[p] + 1] += 1
            for c in range(ncell):
                start[c + 1] += start[c]
            fill = start[:-1].copy()
            members = np.empty(n, np.int64)
            for p in range(n):
                members[fill[cell[p]]] = p
                fill[cell[p]] += 1
            cap = out_i.shape[0]
            count = 0
            for cx in range(nc[0]):
                for cy in range(nc[1]):
                    for cz in range(nc[2]):
                        c0 = (cx * nc[1] + cy) * nc[2] + cz
                        for s in range(14):       # offset 13 is (0,0,0); 14..26 a half stencil
                            t = 13 + s
                            dx = t // 9 - 1
                            dy = (t // 3) % 3 - 1
                            dz = t % 3 - 1
                            ox = cx + dx
                            oy = cy + dy
                            oz = cz + dz
                            if ox < 0 or ox >= nc[0]:
                                if not per[0]:
                                    continue
                                ox %= nc[0]
                            if oy < 0 or oy >= nc[1]:
                                if not per[1]:
                                    continue
                                oy %= nc[1]
                            if oz < 0 or oz >= nc[2]:
                                if not per[2]:
                                    continue
                                oz %= nc[2]
                            c1 = (ox * nc[1] + oy) * nc[2] + oz
                            for u in range(start[c0], start[c0 + 1]):
                                p = members[u]
                                v0 = u + 1 if s == 0 else start[c1]
                                for v in range(v0, start[c1 + 1]):
                                    q = members[v]
                                    d2 = 0.0
                                    for a in range(3):
                                        d = x[q, a] - x[p, a]
                                        if per[a]:
                                            d -= length[a] * np.round(d / length[a])
                                        d2 += d * d
                                    if d2 <= reach2:
                                        if count < cap:
                                            out_i[count] = p
                                            out_j[count] = q
                                        count += 1
            return count

        _kernel = candidates
    return _kernel


def cell_pairs(positions: np.ndarray, radii: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               periodic: tuple[bool, ...], max_gap: float):
    """The result of :func:`porosim.neighbors.close_pairs` (pairs ``i < j`` with gap <=
    ``max_gap``, sorted by (i, j)) by the cell list, or None where it does not apply
    (numba missing, a reach <= 0, or fewer than 3 cells across a periodic axis)."""
    n = len(radii)
    reach = 2.0 * float(radii.max()) + float(max_gap) if n else 0.0
    if n < 2 or not reach > 0:
        return None
    try:
        kernel = _compile()
    except ImportError:
        return None
    lengths = np.asarray(hi, float) - np.asarray(lo, float)
    per = np.array([bool(p) for p in periodic])
    x = np.asarray(positions, float) - lo
    if per.any():
        x = x.copy()
        x[:, per] = np.mod(x[:, per], lengths[per])
    width = max(reach, (float(np.prod(lengths)) / (CELLS_PER_SPHERE * n)) ** (1 / 3))
    fine = np.floor(lengths / reach).astype(np.int64)     # the most cells the reach allows
    if np.any(per & (fine < 3)):
        return None
    nc = np.maximum(1, np.floor(lengths / width)).astype(np.int64)
    nc = np.where(per, np.maximum(nc, 3), nc)
    reach2 = (reach * (1.0 + 1e-9)) ** 2
    cap = 8 * n
    while True:
        out_i = np.empty(cap, np.int64)
        out_j = np.empty(cap, np.int64)
        count = kernel(np.ascontiguousarray(x), nc, lengths, per, reach2, out_i, out_j)
        if count <= cap:
            break
        cap = count
    return pair_gaps(out_i[:count], out_j[:count], positions, radii, lengths, periodic, max_gap)
