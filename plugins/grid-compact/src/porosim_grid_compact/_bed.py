"""The compact bed on plain arrays: grid sizes, Algorithm 1, Algorithm 2, pruning.

No porosim object is needed here, so the kernels can be tested on their own.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ._compact import (ITERATION_CAP, KEPT, PRUNED, DELETED, _compact_bed,
                       _initial_positions, cell_grid)

#: relative safety gap (of the mean radius) kept between spheres and planes, so that
#: touching spheres stay apart in floating point; far below any physical tolerance
MARGIN = 1e-9


@dataclass
class CompactBed:
    """Result of :func:`compact_bed` (all lengths in metres)."""

    positions: np.ndarray          # (n_kept, 3)
    radii: np.ndarray              # (n_kept,)
    shape: tuple                   # (ni, nj, nk) grid generated
    n_generated: int
    n_pruned: int
    n_moved_back: int              # spheres moved back from an overlap found by the cell list
    n_deleted: int                 # spheres removed (overlap across a periodic seam)
    moves: int                     # compaction moves in total
    reach: np.ndarray              # (3,) highest coordinate reached by the kept spheres
    filled: tuple = (True, True, True)  # per axis: the grid overflowed the box (last slab pruned)
    times: dict = field(default_factory=dict)
    attempts: int = 1              # grids built (automatic overfill)


class IterationCapError(RuntimeError):
    """A sphere needed more than ``max_iterations`` compaction moves."""

    def __init__(self, index, max_iterations):
        super().__init__(
            f"compaction of sphere {index} did not bring its three plane distances below "
            f"rho within max_iterations={max_iterations} moves; raise max_iterations or rho")
        self.index = index


def grid_shape(lengths, r_mean, rho_abs, overfill):
    """N_w = L_w / (2 r_avg + rho), each scaled by the overfill factor (Section 2.1.2);
    ``overfill`` is one factor or one per axis."""
    lengths = np.asarray(lengths, float)
    base = lengths / (2.0 * r_mean + rho_abs)
    f = np.broadcast_to(np.asarray(overfill, float), (3,))
    return tuple(int(max(1, math.ceil(fa * b))) for fa, b in zip(f, base))


def compact_bed(lo, hi, periodic, sample_radii, r_mean, *, rho_abs, noise_abs, overfill,
                n_neighbor, max_iterations, rng):
    """Generate, place, compact and prune a bed filling the box [lo, hi].

    ``sample_radii(n, rng)`` draws n radii.  Returns a :class:`CompactBed`.
    Raises :class:`IterationCapError` when a sphere hits the iteration cap.
    """
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    per = np.array([bool(b) for b in periodic], dtype=np.bool_)
    t0 = time.perf_counter()
    ni, nj, nk = grid_shape(hi - lo, r_mean, rho_abs, overfill)
    n = ni * nj * nk
    radii = np.ascontiguousarray(sample_radii(n, rng), dtype=np.float64)
    noise = rng.random((n, 3))
    noise *= noise_abs
    margin = MARGIN * r_mean
    t1 = time.perf_counter()
    init = np.empty((n, 3))
    _initial_positions(radii, noise, ni, nj, nk, lo, margin, init)
    del noise
    t2 = time.perf_counter()
    cell, ncell, rb = cell_grid(lo, hi, radii, margin)
    pos = np.empty((n, 3))
    status = np.zeros(n, np.int8)
    counters = np.zeros(4, np.int64)
    code = _compact_bed(radii, init, ni, nj, nk, lo, hi, per, float(rho_abs), int(n_neighbor),
                        margin, int(max_iterations), cell, ncell, rb, pos, status, counters)
    if code == ITERATION_CAP:
        raise IterationCapError(int(counters[3]), max_iterations)
    del init
    t3 = time.perf_counter()
    keep = status == KEPT
    st = keep.reshape(nk, nj, ni)
    filled = (not st[:, :, -1].any(), not st[:, -1, :].any(), not st[-1].any())
    kp = pos[keep]
    kr = radii[keep]
    reach = (kp + kr[:, None]).max(axis=0) if len(kr) else lo.copy()
    bed = CompactBed(
        positions=kp, radii=kr, shape=(ni, nj, nk), n_generated=n,
        n_pruned=int(np.count_nonzero(status == PRUNED)), n_moved_back=int(counters[1]),
        n_deleted=int(np.count_nonzero(status == DELETED)), moves=int(counters[0]),
        reach=reach, filled=filled,
        times={"generate": t1 - t0, "place": t2 - t1, "compact": t3 - t2},
    )
    return bed
