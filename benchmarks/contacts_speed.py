"""What ``Packing.contacts()`` costs on large beds: the pair search and the graph, apart.

Beds of N spheres on a jittered simple cubic lattice (every sphere touches its six
neighbours within the tolerance; periodic cube), N = 10^4 ... 10^6. Per size, in one run:
the k-d tree pair search (``contact_pairs``), the graph built edge by edge with
``networkx.Graph.add_edges_from`` (what 0.1 did), and the bulk build of :mod:`porosim.graph`
that ``contacts()`` now uses; the ratio of the two graph builds, and the total.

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
    start = time.perf_counter()
    out = f(*args)
    return out, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/contacts_speed.md"))
    args = parser.parse_args()
    rows = []
    for n in args.sizes:
        bed = lattice_bed(n)
        tolerance = 0.01 * float(bed.radii[0])
        (i, j, gap), t_pairs = timed(bed.contact_pairs, tolerance)
        slow, t_slow = timed(edge_by_edge, bed.radii, i, j, gap)
        del slow
        fast, t_fast = timed(contact_graph, bed.radii, i, j, gap)
        assert fast.number_of_edges() == len(i)
        rows.append((len(bed), len(i), t_pairs, t_slow, t_fast, t_slow / t_fast, t_pairs + t_fast))
        print(f"N={len(bed):>8}  edges={len(i):>8}  pairs {t_pairs:6.2f} s  graph edge-by-edge "
              f"{t_slow:6.2f} s  bulk {t_fast:6.2f} s  ({t_slow / t_fast:4.1f}x)  "
              f"contacts() {t_pairs + t_fast:6.2f} s", flush=True)
    lines = [
        "# Contact graphs of large beds",
        "",
        f"`benchmarks/contacts_speed.py`, {datetime.date.today()}, {platform.processor() or platform.machine()}, "
        "one process; jittered simple cubic beds in a periodic cube, every sphere with six contacts.",
        "",
        "| spheres | edges | pair search (s) | graph, edge by edge (s) | graph, bulk (s) | bulk speed-up | `contacts()` total (s) |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {n:,} | {m:,} | {a:.2f} | {b:.2f} | {c:.2f} | {r:.1f}x | {t:.2f} |"
              for n, m, a, b, c, r, t in rows]
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
