"""Slab decomposition of the lattice along the flow axis, balanced by fluid cells.

The lattice ``[z, y, x]`` (flow along z, with the pressure drive's buffer layers) is cut
into R slabs of whole z planes, one per rank.  Each slab exchanges one ghost plane with
each neighbour (the D3Q19 links reach one cell), so a slab must hold at least
``HALO`` planes.  The cuts balance the work: by default the fluid cells (what the
boundary links and a pore-only kernel cost), else the volume (what the dense kernel, the
one the slabs run, costs), as waLBerla's and Palabos's load balancers weigh fluid cells
over volume.
"""

from __future__ import annotations

import numpy as np

from porosim.errors import ParameterError

HALO = 1  # ghost planes exchanged per face (D3Q19: one cell)


def balanced(weights, ranks: int, minimum: int = HALO) -> np.ndarray:
    """Plane boundaries ``b`` (``ranks + 1``, ``b[0] = 0``, ``b[-1] = len(weights)``): rank r
    owns planes ``b[r]:b[r + 1]``, at least ``minimum`` of them, cut where the cumulative
    weight crosses r / ranks of the total."""
    w = np.asarray(weights, dtype=float)
    n = w.size
    check_ranks(n, ranks, minimum)
    total = float(w.sum())
    cum = np.concatenate([[0.0], np.cumsum(w)])
    b = np.empty(ranks + 1, dtype=np.int64)
    b[0], b[-1] = 0, n
    for r in range(1, ranks):
        if total > 0:
            # the cut whose cumulative weight is nearest r / ranks of the total
            goal = total * r / ranks
            i = int(np.searchsorted(cum, goal))
            if i > 0 and goal - cum[i - 1] <= cum[min(i, n)] - goal:
                i -= 1
        else:
            i = round(n * r / ranks)
        b[r] = min(max(i, b[r - 1] + minimum), n - (ranks - r) * minimum)
    return b


def from_counts(counts, n: int, ranks: int) -> np.ndarray:
    """Boundaries from an explicit ``decomposition`` (planes per rank), validated."""
    counts = [int(c) for c in counts]
    if len(counts) != ranks:
        raise ParameterError(f"decomposition={counts!r} is invalid: it has {len(counts)} slabs "
                             f"for {ranks} MPI ranks; give one plane count per rank")
    thin = [(r, c) for r, c in enumerate(counts) if c < HALO]
    if thin:
        r, c = thin[0]
        raise ParameterError(f"decomposition={counts!r} is invalid: slab {r} has {c} planes, "
                             f"thinner than the halo ({HALO} plane): every slab needs >= {HALO}")
    if sum(counts) != n:
        raise ParameterError(f"decomposition={counts!r} is invalid: its planes add up to "
                             f"{sum(counts)}, the lattice has {n} along the flow axis")
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


def check_ranks(n: int, ranks: int, minimum: int = HALO):
    """More ranks than slabs of ``minimum`` planes fit in ``n`` planes: ParameterError."""
    if ranks * minimum > n:
        raise ParameterError(f"MPI ranks={ranks} is invalid for this lattice: it has {n} planes "
                             f"along the flow axis, and every slab needs >= {minimum} (the halo); "
                             f"use at most {n // minimum} ranks or a finer resolution")


def table(bounds, fluid_per_rank, cells_per_plane: int) -> str:
    """The decomposition as text: per rank its planes and its share of the fluid cells."""
    total = max(1, int(sum(fluid_per_rank)))
    rows = [f"lbm decomposition: {len(bounds) - 1} slabs along the flow axis, "
            f"{int(bounds[-1])} planes of {cells_per_plane} cells"]
    for r in range(len(bounds) - 1):
        n = int(bounds[r + 1] - bounds[r])
        f = int(fluid_per_rank[r])
        rows.append(f"  rank {r:>4}: planes {int(bounds[r]):>6}-{int(bounds[r + 1]) - 1:<6} "
                    f"({n} planes, {n * cells_per_plane} cells, {f} fluid = "
                    f"{100.0 * f / total:.1f} % of the fluid)")
    share = np.asarray(fluid_per_rank, float) / (total / (len(bounds) - 1))
    rows.append(f"  imbalance (largest fluid share / mean): {share.max():.3f}")
    return "\n".join(rows)
