"""Where a pressure-drive LBM step's time goes, on the paper's 0.60 filter bed.

Why this exists: the first Figure 10 point of benchmarks/filter_paper.py (64^3, 0.60) ran at
0.7 MLUPS, against 35 MLUPS of the kernel alone (docs/benchmarks/lbm_speed.md).  This
script times the parts of one step - the generated stream-collide kernel, the bounce-back
links (``_kernels._apply_links``), the inlet/outlet planes - with one and two threads, CPU
time beside wall time, and the links kernel as it was (one parallel region per direction,
18 a step: ``links_by_direction`` below) against the current one (one region over all
links).  Variants alternate within each repeat; medians of the repeats.

    .venv/bin/python benchmarks/lbm_step_parts.py --n 64 --steps 100 --repeats 3

writes docs/benchmarks/lbm_step_parts.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import prange

sys.path.insert(0, str(Path(__file__).resolve().parent))
import filter_paper  # noqa: E402  the bed, cube and radii of the paper's filter

from porosim_lbm import _kernels  # noqa: E402
from porosim_lbm._driver import FlowProblem  # noqa: E402
from porosim_lbm.lattice import OPPOSITE  # noqa: E402
from porosim_lbm.solver import LBMSolver  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "lbm_step_parts.md"
_OPP = OPPOSITE.copy()


@numba.njit(parallel=True, error_model="numpy", boundscheck=False)
def links_by_direction(f, off, npad, shift, q_ptr, cell, b, c):
    """The links kernel before this benchmark: a parallel loop per direction (18 regions)."""
    for q in range(1, 19):
        qo = _OPP[q]
        sh = shift[q]
        bq = off + q * npad
        bo = off + qo * npad
        for k in prange(q_ptr[q], q_ptr[q + 1]):
            s = cell[k]
            n = s + sh
            v1 = f[bo + n]
            v = v1
            if b[k] != 0.0:
                v += b[k] * (f[bo + n + sh] - v1)
            if c[k] != 0.0:
                v += c[k] * (f[bq + n] - v1)
            f[bq + s] = v


def problem(n, threads, precision="float64"):
    """The solver's pressure-drive lattice of the 0.60 bed at n^3 (flow along z)."""
    p, _ = filter_paper.dense_bed(filter_paper.FIG10)
    s = LBMSolver(resolution=n, tau=filter_paper.TAU_DENSE, precision=precision,
                  **{k: v for k, v in filter_paper.LBM.items() if k != "threads"})
    dx, shape, solid, (centres, radii), _ = s.grid(p)
    nb = 2 + n // 32
    pad = np.zeros((nb,) + solid.shape[1:], dtype=bool)
    isolid = np.concatenate([pad, solid, pad], axis=0)
    return FlowProblem(isolid, (False,) * 3, drive="pressure", tau=filter_paper.TAU_DENSE,
                       precision=precision, spheres=(centres + [0.0, 0.0, nb], radii),
                       boundary="cli", threads=threads)


def timed(fn, *args):
    c, w = time.process_time(), time.perf_counter()
    fn(*args)
    return time.process_time() - c, time.perf_counter() - w


def parts(pr, steps, links):
    """CPU and wall seconds per step of the kernel, the links and the inlet/outlet."""
    f, NP = pr.f, pr.np_
    nz, ny, nx = pr.shape
    t = pr.dtype.type
    args = (*pr.rows, t(0.0), t(0.0), t(0.0), t(pr.wp), t(pr.wm), t(pr.nl))
    first, second = pr._step_functions()
    q_ptr, cell, b, c = pr.links
    acc = {"kernel": np.zeros(2), "links": np.zeros(2), "inlet/outlet": np.zeros(2)}
    for i in range(steps):
        off = 0 if i % 2 == 0 else 19 * NP
        acc["inlet/outlet"] += timed(_kernels._neem_planes, f, off, nx, ny, nz, 1.0005, 0.9995,
                                     pr.nl)
        acc["links"] += timed(links, f, off, NP, pr.shifts, q_ptr, cell, b, c)
        acc["kernel"] += timed(first if off == 0 else second, f, *args)
    return {k: v / steps for k, v in acc.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    variants = {"per direction (18 regions)": links_by_direction,
                "one region (now)": _kernels._apply_links}
    threads = [t for t in (1, 2) if t <= numba.config.NUMBA_NUM_THREADS]
    probs = {t: problem(args.n, t) for t in threads}
    for t, pr in probs.items():   # compile and warm every variant before timing
        pr.initialise(0.0)
        numba.set_num_threads(t)
        for links in variants.values():
            parts(pr, 2, links)
    samples = {}
    for _ in range(args.repeats):
        for t, pr in probs.items():
            numba.set_num_threads(t)
            for name, links in variants.items():
                samples.setdefault((t, name), []).append(parts(pr, args.steps, links))
    pr = probs[threads[0]]
    cells = int(np.prod(pr.shape))
    md = ["# lbm: where a pressure-drive step's time goes (the filter's 0.60 bed)", "",
          f"Generated by `benchmarks/lbm_step_parts.py --n {args.n} --steps {args.steps} "
          f"--repeats {args.repeats}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). "
          f"Dense 0.60 bed of the paper's filter, {args.n}^3 plus the pressure drive's buffer "
          f"layers ({cells} cells, {pr.fluid.mean():.3f} fluid), {pr.n_links} bounce-back "
          f"links ({pr.n_links / pr.fluid.sum():.2f} per fluid cell), CLI, float64, two "
          "lattices. Milliseconds per step, median over repeats, variants interleaved; the "
          "machine is shared (other jobs run): wall above CPU with one thread is their load.",
          "", "| threads | links kernel | kernel CPU | kernel wall | links CPU | links wall "
          "| in/out CPU | step CPU | step wall | MLUPS (wall) |",
          "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    steps = {}
    for (t, name), rows in samples.items():
        med = {k: [statistics.median(r[k][j] for r in rows) for j in (0, 1)] for k in rows[0]}
        cpu = sum(v[0] for v in med.values())
        wall = sum(v[1] for v in med.values())
        steps[t, name] = (cpu, wall, med)
        md.append(f"| {t} | {name} | {1e3 * med['kernel'][0]:.2f} | {1e3 * med['kernel'][1]:.2f}"
                  f" | {1e3 * med['links'][0]:.2f} | {1e3 * med['links'][1]:.2f} | "
                  f"{1e3 * med['inlet/outlet'][0]:.2f} | {1e3 * cpu:.2f} | {1e3 * wall:.2f} | "
                  f"{cells / wall / 1e6:.1f} |")
    one = steps.get((1, "one region (now)"))
    if one:
        cpu, wall, med = one
        md += ["", f"Reading: on one thread the links take {med['links'][0] / cpu:.0%} of a "
               f"step's CPU time ({1e3 * med['links'][0]:.1f} ms against "
               f"{1e3 * med['kernel'][0]:.1f} ms for the stream-collide kernel over all "
               f"{cells} cells): each link touches four scattered populations."]
        for name in variants:
            two = steps.get((2, name))
            if two:
                md.append(f"With two threads and the {name} links, a step took "
                          f"{two[1] / wall:.1f}x the wall time of one thread "
                          f"({two[0] / cpu:.1f}x its CPU time: waiting threads spin).")
    md.append("")
    tmp = OUT.with_name(OUT.name + ".tmp")
    tmp.write_text("\n".join(md))
    tmp.replace(OUT)
    print("\n".join(md))


if __name__ == "__main__":
    main()
