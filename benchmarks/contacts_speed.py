"""What ``Packing.contacts()`` costs on large beds: the pair search and the graph, apart.

Beds of N spheres on a jittered simple cubic lattice (every sphere touches its six
neighbours within the tolerance; periodic cube), N = 10^4 ... 10^6. Per size, in one run
(CPU times, ``time.process_time``): the pair search by the k-d tree
(:func:`porosim.neighbors.close_pairs`) and by the numba cell list that ``contact_pairs``
takes on large beds (:mod:`porosim.cellpairs`); the graph built edge by edge with
``networkx.Graph.add_edges_from``, and the lazily built graph of :mod:`porosim.graph` that
``contacts()`` returns, with the cost of then reading every edge's ``gap`` (a traversal
builds the dicts). The target: ``contacts()`` of 10^6 spheres under 5 s.

Usage::

    .venv/bin/python benchmarks/contacts_speed.py [--sizes 10000 100000 1000000]
        [--out docs/benchmarks/contacts_speed.md]
"""

from __future__ import annotations

import argparse
import datetime
import platform
import time
from pathlib import Path

import networkx as nx
import numpy as np

import porosim
from porosim.graph import contact_graph


def lattice_bed(n: int, seed: int = 0) -> porosim.Packing:
    """About ``n`` spheres of radius 0.4995 a on a jittered simple cubic lattice (spacing a)."""
    m = round(n ** (1 / 3))
    a = 1.0 / m
    grid = (np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * a
    rng = np.random.default_rng(seed)
    positions = np.mod(grid + rng.normal(0.0, 1e-5 * a, grid.shape), 1.0)
    cell = porosim.domain("box", lengths=(1.0, 1.0, 1.0), periodic=(True, True, True))
    return porosim.Packing(positions=positions, radii=np.full(len(grid), 0.4995 * a), domain=cell)


def edge_by_edge(radii, i, j, gap) -> nx.Graph:
    g = nx.Graph()
    g.add_nodes_from(zip(range(len(radii)), ({"radius": r} for r in radii.tolist())))
    g.add_weighted_edges_from(zip(i.tolist(), j.tolist(), gap.tolist()), weight="gap")
    return g


def timed(f, *args):
    start = time.process_time()
    out = f(*args)
    return out, time.process_time() - start


def traverse(g) -> float:
    return sum(d for _, _, d in g.edges(data="gap"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/contacts_speed.md"))
    args = parser.parse_args()
    rows = []
    from porosim.cellpairs import cell_pairs
    from porosim.neighbors import close_pairs
    warm = lattice_bed(30_000)      # compile or load the cell-list kernel first
    warm.contact_pairs(0.01 * float(warm.radii[0]))
    for n in args.sizes:
        bed = lattice_bed(n)
        tolerance = 0.01 * float(bed.radii[0])
        lo, hi = bed.domain.bounds
        geo = (bed.positions, bed.radii, lo, hi, bed.domain.periodic, tolerance)
        (ik, jk, gk), t_tree = timed(close_pairs, *geo)
        (i, j, gap), t_cells = timed(cell_pairs, *geo)
        assert all(np.array_equal(a, b) for a, b in zip((i, j, gap), (ik, jk, gk)))
        slow, t_slow = timed(edge_by_edge, bed.radii, i, j, gap)
        g, t_lazy = timed(contact_graph, bed.radii, i, j, gap)
        total, t_walk = timed(traverse, g)
        assert g.number_of_edges() == len(i) and total == traverse(slow)
        del slow, g
        t_contacts = t_cells + t_lazy
        rows.append((len(bed), len(i), t_tree, t_cells, t_slow, t_lazy, t_walk, t_contacts))
        print(f"N={len(bed):>8}  edges={len(i):>8}  pairs k-d tree {t_tree:6.2f} s, cells {t_cells:6.2f} s; "
              f"graph edge by edge {t_slow:6.2f} s, lazy {t_lazy:6.2f} s, + traversal {t_walk:6.2f} s; "
              f"contacts() {t_contacts:6.2f} s", flush=True)
    lines = [
        "# Contact graphs of large beds",
        "",
        f"`benchmarks/contacts_speed.py`, {datetime.date.today()}, {platform.processor() or platform.machine()}, "
        "one process, CPU times (`time.process_time`); jittered simple cubic beds in a periodic cube, every "
        "sphere with six contacts. `contacts()` = cell-list pairs + the lazy graph (its dicts are made when "
        "first read); \"+ traversal\" is reading every edge's gap afterwards, which builds them all. "
        "Both pair searches give the same arrays (checked). Target: `contacts()` of 10^6 spheres under 5 s.",
        "",
        "| spheres | edges | pairs, k-d tree (s) | pairs, cell list (s) | graph edge by edge (s) "
        "| lazy graph (s) | + traversal of every edge (s) | `contacts()` (s) | `contacts()` + traversal (s) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {n:,} | {m:,} | {a:.2f} | {b:.2f} | {c:.2f} | {d:.2f} | {w:.2f} | {t:.2f} | {t + w:.2f} |"
              for n, m, a, b, c, d, w, t in rows]
    big = [r for r in rows if r[0] >= 10 ** 6]
    if big:
        t = big[-1][-1]
        lines += ["", f"10^6 spheres: `contacts()` in {t:.2f} s, target 5 s {'met' if t < 5 else 'missed'}; "
                  f"with a traversal of every edge {t + big[-1][6]:.2f} s. `contact_pairs()` alone "
                  f"{big[-1][3]:.2f} s: the array route for larger beds."]
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
