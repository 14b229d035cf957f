"""Speed of the lbm kernel against lbmpy and the memory-bandwidth roof, side by side.

Writes docs/benchmarks/lbm_speed.md (and .json).  In one run:

* a STREAM triad (numba, 1 and 2 threads) measures the bandwidth roof: a two-array D3Q19
  update moves 3 x 19 values per cell (load, store and the store's write-allocate), so the
  roof is  triad_real_bandwidth / (57 x itemsize)  with real = counted x 4/3;
* porosim's generated kernel on a periodic 128^3 box (double and float32, 1 and 2 threads),
  the whole time step (ghost-layer fill included);
* lbmpy 2.0 (generated C, AVX-512, fzyx layout, TRT) on the same box, kernel only and with
  a numpy ghost-layer copy for the periodicity (its usual set-up);
* a porosity-0.4 bed (overlapping spheres, 16 cells across), half-way and CLI links: the
  dense kernel (two lattices and AA in place) against the pore-only list
  (``kernel="pores"``), wall and CPU time per step, interleaved;
* memory per cell (and per fluid cell) and the projection to the paper's 512^3 grid.

lbmpy is a benchmark-only dependency: ``.venv/bin/pip install lbmpy``.
Run: .venv/bin/python benchmarks/lbm_speed.py [--n 128] [--steps 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import time
from pathlib import Path

import numba
import numpy as np
from numba import prange

from porosim_lbm._driver import FlowProblem
from porosim_lbm._pores import PoreProblem
from porosim_lbm.voxel import voxelise

ROOT = Path(__file__).resolve().parents[1]


@numba.njit(parallel=True, cache=True)
def _triad(a, b, c, s):
    for i in prange(a.size):
        a[i] = b[i] + s * c[i]


def triad(threads, n=2 ** 26, reps=10):
    """Counted triad bandwidth (GB/s, 24 bytes per element), median of ``reps``."""
    numba.set_num_threads(threads)
    a, b, c = np.zeros(n), np.ones(n), np.ones(n)
    _triad(a, b, c, 3.0)
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        _triad(a, b, c, 3.0)
        ts.append(time.perf_counter() - t)
    return 24 * n / np.median(ts) / 1e9


def ours(n, dtype, threads, steps, streaming="two"):
    numba.set_num_threads(threads)
    solid = np.zeros((n, n, n), bool)
    p = FlowProblem(solid, (True, True, True), precision=dtype, threads=threads,
                    streaming=streaming)
    p.initialise(1e-6)
    p.steps(2, 1e-6)  # compile / warm up
    t = time.perf_counter()
    p.steps(steps, 1e-6)
    el = time.perf_counter() - t
    return n ** 3 * steps / el / 1e6, el / steps, p


_LBMPY = {}


def lbmpy_kernel(dtype, threads):
    key = (dtype, threads)
    if key not in _LBMPY:
        import pystencils as ps
        from lbmpy import LBMConfig, LBMOptimisation, LBStencil, Method, Stencil
        from lbmpy.creationfunctions import create_lb_update_rule
        src, dst = ps.fields(f"src(19), dst(19): {dtype}[3D]", layout="fzyx")
        cfg = LBMConfig(stencil=LBStencil(Stencil.D3Q19), method=Method.TRT,
                        relaxation_rates=[1.0, 1.2], compressible=False)
        opt = LBMOptimisation(symbolic_field=src, symbolic_temporary_field=dst)
        rule = create_lb_update_rule(lbm_config=cfg, lbm_optimisation=opt)
        kc = ps.CreateKernelConfig(target=ps.Target.X86_AVX512, data_type=dtype,
                                   default_dtype=dtype, cpu_openmp=threads,
                                   cpu_vectorize_info={"assume_inner_stride_one": True})
        _LBMPY[key] = ps.create_kernel(rule, config=kc).compile()
    return _LBMPY[key]


def _ghost_copy(a):
    """Periodic ghost layers of an (x, y, z, q) Fortran-ordered array, numpy slicing."""
    for ax in range(3):
        lo = [slice(None)] * 4
        hi = [slice(None)] * 4
        lo[ax], hi[ax] = 0, -2
        a[tuple(lo)] = a[tuple(hi)]
        lo[ax], hi[ax] = -1, 1
        a[tuple(lo)] = a[tuple(hi)]


def lbmpy_run(n, dtype, threads, steps):
    kern = lbmpy_kernel(dtype, threads)
    a = np.zeros((n + 2,) * 3 + (19,), dtype=dtype, order="F")
    b = np.zeros_like(a)
    kern(src=a, dst=b)
    t = time.perf_counter()
    for _ in range(steps):
        kern(src=a, dst=b)
        a, b = b, a
    k_only = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(steps):
        _ghost_copy(a)
        kern(src=a, dst=b)
        a, b = b, a
    with_copy = time.perf_counter() - t
    return n ** 3 * steps / k_only / 1e6, n ** 3 * steps / with_copy / 1e6


def bed(n, porosity=0.4, diameter=16, seed=0):
    """Overlapping (Boolean-model) spheres with the given porosity, exp(-n V) = porosity:
    (solid [z, y, x], centres, radii) in cells."""
    rng = np.random.default_rng(seed)
    r = diameter / 2
    count = int(-np.log(porosity) * n ** 3 / (4 / 3 * np.pi * r ** 3))
    centres, radii = rng.random((count, 3)) * n, np.full(count, r)
    return voxelise(centres, radii, (n, n, n), (True,) * 3), centres, radii


#: the bed's codes: (label, class, streaming)
BED_CODES = (("two dense", FlowProblem, "two"), ("AA dense", FlowProblem, "aa"),
             ("pores", PoreProblem, "aa"))


def bed_problems(solid, centres, radii):
    """One problem per (boundary, code), initialised and warmed up (compiled)."""
    out = {}
    for boundary in ("halfway", "cli"):
        for label, cls, streaming in BED_CODES:
            p = cls(solid, (True,) * 3, streaming=streaming, boundary=boundary,
                    spheres=(centres, radii))
            p.initialise(1e-6)
            for threads in (1, 2):
                numba.set_num_threads(threads)
                p.threads = threads
                p.steps(2, 1e-6)
            out[boundary, label] = p
    return out


def bed_step(p, threads, steps):
    """(wall, CPU) seconds per step of ``steps`` steps on ``threads`` threads."""
    numba.set_num_threads(threads)
    p.threads = threads
    w, c = time.perf_counter(), time.process_time()
    p.steps(steps, 1e-6)
    return (time.perf_counter() - w) / steps, (time.process_time() - c) / steps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-lbmpy", action="store_true")
    args = ap.parse_args()
    n, steps = args.n, args.steps
    have_lbmpy = not args.no_lbmpy
    if have_lbmpy and importlib.util.find_spec("lbmpy") is None:
        have_lbmpy = False
        print("lbmpy not installed: skipping it (.venv/bin/pip install lbmpy)")
    triads = {1: [], 2: []}
    solid, centres, radii = bed(n)
    problems = bed_problems(solid, centres, radii)
    results = {}
    for rep in range(args.repeats):  # interleave so that load changes hit all alike
        for threads in (1, 2):  # the roof, measured beside the kernels in every repeat
            bw = triad(threads)
            triads[threads].append(bw)
            print(f"triad {threads} thread(s): {bw:.1f} GB/s counted", flush=True)
        for dtype in ("float64", "float32"):
            for threads in (1, 2):
                m, _, _ = ours(n, dtype, threads, steps)
                results.setdefault(("porosim two lattices", dtype, threads), []).append(m)
                m, _, _ = ours(n, dtype, threads, steps, streaming="aa")
                results.setdefault(("porosim AA in place", dtype, threads), []).append(m)
                if have_lbmpy:
                    k_only, with_copy = lbmpy_run(n, dtype, threads, steps)
                    results.setdefault(("lbmpy kernel", dtype, threads), []).append(k_only)
                    results.setdefault(("lbmpy + ghost copy", dtype, threads), []).append(with_copy)
        for threads in (1, 2):
            for (boundary, label), p in problems.items():
                results.setdefault(("bed", boundary, label, threads), []).append(
                    bed_step(p, threads, steps))
        print(f"repeat {rep + 1}/{args.repeats} done", flush=True)
    roof = {t: float(np.median(v)) for t, v in triads.items()}
    lines = ["# lbm: kernel speed", "",
             f"Generated by `benchmarks/lbm_speed.py --n {n} --steps {steps} --repeats "
             f"{args.repeats}` ({platform.node()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). "
             "Median over repeats, interleaved; periodic "
             f"{n}^3 box, D3Q19, TRT. Roof = triad real bandwidth (counted x 4/3) / bytes per "
             "update, measured in the same run: 57 values per cell for two lattices (load, "
             "store, write-allocate), 38 for the AA layout in place (load and store of the "
             "same lines). The machine is shared: compare rows of one run, not runs.", "",
             f"Triad (counted): {roof[1]:.1f} GB/s on 1 thread, {roof[2]:.1f} GB/s on 2.", "",
             "| code | precision | threads | MLUPS | roof MLUPS | fraction of roof |",
             "| --- | --- | --- | ---: | ---: | ---: |"]
    table = []
    for key, vals in results.items():
        if key[0] == "bed":
            continue
        code, dtype, threads = key
        m = float(np.median(vals))
        size = 8 if dtype == "float64" else 4
        values = 38 if "AA" in code else 57
        r = roof[threads] * 4 / 3 * 1e9 / (values * size) / 1e6
        lines.append(f"| {code} | {dtype} | {threads} | {m:.1f} | {r:.1f} | {m / r:.2f} |")
        table.append(dict(code=code, precision=dtype, threads=threads, mlups=m, roof=r))
    pores = problems["cli", "pores"]
    porosity = 1 - float(solid.mean())
    lines += ["", f"Porosity-0.4 bed ({n}^3, overlapping spheres 16 cells across, "
              f"porosity {porosity:.3f}), float64, whole time step (ghost fill, links and "
              "kernel), wall and CPU time per step (CPU: all threads), median over repeats. "
              "The dense kernel updates every cell of the box and applies the bounce-back "
              f"links in a pass of their own ({problems['cli', 'AA dense'].n_links / n ** 3:.2f} "
              "links per cell); the pore list (`kernel=\"pores\"`) updates the "
              f"{pores.n_cells} fluid cells only, half-way bounce-back in its neighbour table "
              f"and the {pores.list_links[1].size} CLI links with a weight inside its kernels:", "",
              "| threads | links | two dense ms | AA dense ms | pores ms | pores CPU ms "
              "| AA dense CPU ms | speed-up over AA dense (wall) | (CPU) | over two dense (wall) |",
              "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for threads in (1, 2):
        for boundary in ("halfway", "cli"):
            w = {lab: float(np.median([a for a, _ in results[("bed", boundary, lab, threads)]]))
                 for lab, _, _ in BED_CODES}
            c = {lab: float(np.median([b for _, b in results[("bed", boundary, lab, threads)]]))
                 for lab, _, _ in BED_CODES}
            lines.append(f"| {threads} | {boundary} | {w['two dense'] * 1e3:.1f} | "
                         f"{w['AA dense'] * 1e3:.1f} | {w['pores'] * 1e3:.1f} | "
                         f"{c['pores'] * 1e3:.1f} | {c['AA dense'] * 1e3:.1f} | "
                         f"{w['AA dense'] / w['pores']:.2f} | {c['AA dense'] / c['pores']:.2f} | "
                         f"{w['two dense'] / w['pores']:.2f} |")
            table.append(dict(code="bed", threads=threads, boundary=boundary,
                              wall=w, cpu=c))
    # memory
    p = problems["cli", "AA dense"]
    cells = n ** 3
    links_per_cell = p.n_links / cells
    lines += ["", "Memory per cell of the box (dense: populations with ghost layers and force "
              "mask, plus the bounce-back link tables, a 4-byte cell index and two weights per "
              "link; pores: populations, neighbour table and link records of the fluid cells, "
              "block padding included):", "",
              "| layout | precision | bytes/cell (this bed) | bytes/fluid cell | 512^3 total |",
              "| --- | --- | ---: | ---: | ---: |"]
    for slots, layout in ((39, "two lattices"), (20, "AA in place")):
        for size, name in ((8, "float64"), (4, "float32")):
            pc = (slots * p.np_ * size + p.n_links * (4 + 2 * size)) / cells
            total = slots * 514 ** 3 * size + links_per_cell * 512 ** 3 * (4 + 2 * size)
            lines.append(f"| {layout} | {name} | {pc:.0f} | {pc / porosity:.0f} | "
                         f"{total / 2 ** 30:.1f} GiB |")
    for name in ("float64", "float32"):
        q = pores if name == "float64" else PoreProblem(solid, (True,) * 3, precision=name,
                                                        boundary="cli", spheres=(centres, radii))
        per_fluid = q.bytes_per_cell
        lines.append(f"| pores (AA, list) | {name} | {per_fluid * porosity:.0f} | "
                     f"{per_fluid:.0f} | {per_fluid * porosity * 512 ** 3 / 2 ** 30:.1f} GiB |")
    lines += ["", "The 512^3 column assumes the same sphere size in cells and porosity (links "
              "per cell as here; larger spheres have fewer links per cell). Pore list per fluid "
              "cell: 152 B of populations (76 B float32) and 72 B of neighbour table, the rest "
              "CLI link records (two 4-byte offsets and a weight each) and block padding.", ""]
    out = ROOT / "docs" / "benchmarks" / "lbm_speed.md"
    out.write_text("\n".join(lines))
    (ROOT / "docs" / "benchmarks" / "lbm_speed.json").write_text(json.dumps(table, indent=1))
    print("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
