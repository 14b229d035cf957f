"""Speed of the lbm kernel against lbmpy and the memory-bandwidth roof, side by side.

Writes docs/benchmarks/lbm_speed.md (and .json).  In one run:

* a STREAM triad (numba, 1 and 2 threads) measures the bandwidth roof: a two-array D3Q19
  update moves 3 x 19 values per cell (load, store and the store's write-allocate), so the
  roof is  triad_real_bandwidth / (57 x itemsize)  with real = counted x 4/3;
* porosim's generated kernel on a periodic 128^3 box (double and float32, 1 and 2 threads),
  the whole time step (ghost-layer fill included);
* lbmpy 2.0 (generated C, AVX-512, fzyx layout, TRT) on the same box, kernel only and with
  a numpy ghost-layer copy for the periodicity (its usual set-up);
* a porosity-0.4 bed (overlapping spheres, 16 cells across) with the dense kernel and the
  pore-only ("sparse") kernel, both with the same bounce-back links;
* memory per cell and the projection to the paper's 512^3 grid.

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


def ours(n, dtype, threads, steps, solid=None, kernel="dense", streaming="two"):
    numba.set_num_threads(threads)
    solid = np.zeros((n, n, n), bool) if solid is None else solid
    p = FlowProblem(solid, (True, True, True), precision=dtype, threads=threads, kernel=kernel,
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
    """Overlapping (Boolean-model) spheres with the given porosity: exp(-n V) = porosity."""
    rng = np.random.default_rng(seed)
    r = diameter / 2
    count = int(-np.log(porosity) * n ** 3 / (4 / 3 * np.pi * r ** 3))
    return voxelise(rng.random((count, 3)) * n, np.full(count, r), (n, n, n), (True,) * 3)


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
    solid = bed(n)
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
            for streaming in ("two", "aa"):
                for kernel in ("dense", "sparse"):
                    _, per_step, p = ours(n, "float64", threads, steps, solid=solid,
                                          kernel=kernel, streaming=streaming)
                    results.setdefault((f"bed {streaming} {kernel}", "float64", threads),
                                       []).append(per_step)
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
    for (code, dtype, threads), vals in results.items():
        if code.startswith("bed"):
            continue
        m = float(np.median(vals))
        size = 8 if dtype == "float64" else 4
        values = 38 if "AA" in code else 57
        r = roof[threads] * 4 / 3 * 1e9 / (values * size) / 1e6
        lines.append(f"| {code} | {dtype} | {threads} | {m:.1f} | {r:.1f} | {m / r:.2f} |")
        table.append(dict(code=code, precision=dtype, threads=threads, mlups=m, roof=r))
    lines += ["", f"Porosity-0.4 bed ({n}^3, overlapping spheres 16 cells across, "
              f"porosity {1 - solid.mean():.3f}), float64, whole time step with the same "
              "bounce-back links:", "",
              "| threads | two dense ms/step | two pore-only | AA dense | AA pore-only "
              "| best speed-up over two dense |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for threads in (1, 2):
        t = {k: float(np.median(results[(f"bed {k}", "float64", threads)]))
             for k in ("two dense", "two sparse", "aa dense", "aa sparse")}
        lines.append(f"| {threads} | {t['two dense'] * 1e3:.1f} | {t['two sparse'] * 1e3:.1f} | "
                     f"{t['aa dense'] * 1e3:.1f} | {t['aa sparse'] * 1e3:.1f} | "
                     f"{t['two dense'] / min(t.values()):.2f} |")
        table.append(dict(code="bed", threads=threads, **{k: v for k, v in t.items()}))
    # memory
    p = FlowProblem(solid, (True,) * 3)
    cells = n ** 3
    links_per_cell = p.n_links / cells
    lines += ["", "Memory per cell (populations with ghost layers and force mask, plus the "
              "bounce-back link tables: 4-byte cell index and two weights per link):", "",
              "| layout | precision | bytes/cell (this bed) | 512^3 total |",
              "| --- | --- | ---: | ---: |"]
    for slots, layout in ((39, "two lattices"), (20, "AA in place")):
        for size, name in ((8, "float64"), (4, "float32")):
            pc = (slots * p.np_ * size + p.n_links * (4 + 2 * size)) / cells
            total = slots * 514 ** 3 * size + links_per_cell * 512 ** 3 * (4 + 2 * size)
            lines.append(f"| {layout} | {name} | {pc:.0f} | {total / 2 ** 30:.1f} GiB |")
    lines += ["", "The 512^3 column assumes the same sphere size in cells (links per cell as "
              "here; larger spheres have fewer links per cell). In place (AA), the paper's "
              "512^3 grid fits 24 GiB in float64 too.", ""]
    out = ROOT / "docs" / "benchmarks" / "lbm_speed.md"
    out.write_text("\n".join(lines))
    (ROOT / "docs" / "benchmarks" / "lbm_speed.json").write_text(json.dumps(table, indent=1))
    print("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
