"""What accuracy costs: the built-in studies of ``porosim.study``, written to docs/accuracy.md.

Each study is one ``porosim.study.sweep`` (in this process), run only if its plugin is
installed:

* ``lbm``: permeability of a simple cubic array of spheres (solid fraction 0.216) against
  Zick & Homsy (1982), J. Fluid Mech. 115, 13-26, Table 2 (K = 7.442): error against the
  cells per sphere diameter (half-way bounce-back against interpolated CLI walls) and
  against the convergence tolerance;
* ``thermal``: temperature error against the time step on a 392-sphere stand-in of the
  Section 5.2 bed of Black & Cheviakov (2022), explicit Euler against backward Euler and
  Crank-Nicolson, with the explicit stability limit marked;
* ``3drsp`` and ``grid-compact``: packer fidelity (fill fraction, KS distance of the radii
  from their law) against the contact parameter (3drsp-method2) and the gap bound rho
  (grid-compact).

Every curve says which setting reaches 1 % error fastest. The page is assembled from one
fragment per study (docs/benchmarks/study_<name>.txt), so ``--only`` re-runs some studies
and keeps the others. Results of each study are kept as netCDF (docs/benchmarks/
study_<name>.nc); ``--resume`` reuses their finished cases instead of recomputing.

Run: .venv/bin/python benchmarks/study_accuracy.py [--quick] [--resume] [--only lbm,thermal,packers]
Writes docs/accuracy.md, docs/benchmarks/study_*.{txt,png,nc}. Never edit those by hand.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import porosim
from porosim import study, units

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "benchmarks"
PAGE = ROOT / "docs" / "accuracy.md"
SECTIONS = ("lbm", "thermal", "packers")
TARGET = 0.01


# --- helpers ------------------------------------------------------------------------------
def available(group: str, name: str) -> str | None:
    """None if the plugin can be used, else why not."""
    if name not in porosim.available(group):
        return f"plugin `{name}` not yet available (not installed)"
    try:
        porosim.registry.load(group, name)
    except Exception as exc:  # a broken plugin must not stop the other studies
        return f"plugin `{name}` not available: {type(exc).__name__}: {exc}"
    return None


def fmt(v, spec: str = ".4g") -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def table(ds, columns: list[tuple[str, str, str]], *, percent: bool = True) -> list[str]:
    """Markdown table, one row per knob setting: the knobs, then ``columns`` (variable,
    heading, format; outputs are seed means), the error (worst seed), the wall time (mean)."""
    knobs = [d for d in ds["wall_time"].dims if d != "seed"]
    head = [ds[k].attrs.get("long_name", k) + ("" if ds[k].attrs.get("units", "1") == "1"
                                                else f" ({ds[k].attrs['units']})") for k in knobs]
    head += [h for _, h, _ in columns]
    if "error" in ds:
        head.append("error (worst seed)")
    head += ["wall time (s)", "cases"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    stacked = ds.stack(setting=knobs)
    for i in range(stacked.sizes["setting"]):
        row = stacked.isel(setting=i)
        cells = [fmt(row[k].item()) for k in knobs]
        ok = row["status"].values == 1
        for var, _, spec in columns:
            vals = row[var].values[ok] if var in row else np.array([])
            cells.append(fmt(float(np.mean(vals)), spec) if len(vals) else "–")
        if "error" in ds:
            e = row["error"].values
            worst = float(np.max(e)) if ok.all() and np.isfinite(e).all() else math.nan
            cells.append(("–" if not math.isfinite(worst) else f"{100 * worst:.3g} %") if percent
                         else fmt(worst, ".3g"))
        cells.append(fmt(float(np.mean(row["wall_time"].values)), ".3g"))
        failed = int((~ok).sum())
        msg = ""
        if failed:
            first = str(row["message"].values[~ok][0])
            msg = f" ({failed} failed: {first[:90]}{'…' if len(first) > 90 else ''})"
        cells.append(f"{int(ok.sum())}/{ok.size}{msg}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def summary_block(ds) -> list[str]:
    return ["Which setting reaches 1 % fastest (the worst seed counts; the reference run itself "
            "is left out):", "", "```", study.summary(ds, TARGET), "```"]


def run_sweep(name: str, case, knobs, *, resume: bool, **kwargs):
    path = OUT / f"study_{name}.nc"
    start = time.perf_counter()
    ds = study.sweep(case, knobs, path=path, resume=resume, progress=sys.stderr.isatty(),
                     target_error=TARGET, **kwargs)
    print(f"[{name}] {ds.attrs['cases_finished']} finished, {ds.attrs['cases_failed']} failed, "
          f"{time.perf_counter() - start:.1f} s", flush=True)
    print(study.summary(ds, TARGET), flush=True)
    return ds


# --- lbm: simple cubic array against Zick & Homsy ------------------------------------------
SC_FRACTION = 0.216
SC_SIDE = 100 * units.um


def sc_array(c: float = SC_FRACTION):
    a = SC_SIDE * (3 * c / (4 * np.pi)) ** (1 / 3)
    cell = porosim.domain("box", lengths=(SC_SIDE,) * 3, periodic=(True, True, True))
    return porosim.Packing(positions=[[SC_SIDE / 2] * 3], radii=[a], domain=cell), a


_LBM_COMPILE: dict[int, float] = {}  # grid size -> seconds of its first (two-step) run


def lbm_sc(cells_per_diameter: float, seed: int = 0, boundary: str = "cli",
           tolerance: float = 1e-6) -> dict:
    """Permeability of the simple cubic array at about ``cells_per_diameter`` (one thread).

    The lbm kernel is generated and compiled for each grid size: the first run at a size
    pays that once (or loads it from numba's disk cache). It is paid here by a two-step run
    before the timed one and reported as ``compile_time`` (the same for every case of that
    size), so that ``wall_time`` is the cost of every later run."""
    packing, a = sc_array()
    n = max(4, round(cells_per_diameter * SC_SIDE / (2 * a)))
    if n not in _LBM_COMPILE:
        start = time.perf_counter()
        with warnings.catch_warnings():  # "not converged after 2 steps": expected
            warnings.simplefilter("ignore")
            try:
                porosim.solver("lbm", resolution=n, tau=1.5, boundary=boundary, max_steps=2,
                               threads=1).run(packing)
            except porosim.PorosimError:
                pass
        _LBM_COMPILE[n] = time.perf_counter() - start
    ds = porosim.solver("lbm", resolution=n, tau=1.5, boundary=boundary, tolerance=tolerance,
                        threads=1).run(packing)
    return {"permeability": (float(ds["permeability"]), "m2", "permeability"), "cells_across": n,
            "steps": float(ds.attrs["steps"]), "compile_time": (_LBM_COMPILE[n], "s"),
            "wall_time": float(ds.attrs["wall_time"])}


def section_lbm(quick: bool, resume: bool) -> str:
    why = available("solvers", "lbm")
    head = ["## Flow: LBM permeability against resolution and tolerance", ""]
    if why:
        return "\n".join(head + [f"*{why}: this study runs once it is installed.*", ""])
    from porosim_lbm.reference import ZICK_HOMSY_SC, sc_permeability
    k_ref = sc_permeability(SC_FRACTION, SC_SIDE)
    a = sc_array()[1]
    grids = (8, 16, 24) if quick else (8, 12, 16, 24, 32, 40, 48)
    d_values = [round(n * 2 * a / SC_SIDE, 2) for n in grids]
    res = run_sweep("lbm_resolution", lbm_sc,
                    {"cells_per_diameter": {"values": d_values, "long_name": "cells per sphere diameter"},
                     "boundary": ["halfway", "cli"]},
                    reference=k_ref, target="permeability", warmup=True, resume=resume, repeat=2,
                    title="LBM, simple cubic array c = 0.216: error against resolution")
    study.plot(res, OUT / "study_lbm_resolution.png")
    tols = (1e-2, 1e-4, 1e-6) if quick else (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
    d_tol = round(24 * 2 * a / SC_SIDE, 2)
    case = functools.partial(lbm_sc, cells_per_diameter=d_tol)
    tol = run_sweep("lbm_tolerance", case, {"tolerance": list(tols)}, reference=k_ref,
                    target="permeability", warmup=True, resume=resume, repeat=3,
                    title=f"LBM, c = 0.216, {d_tol} cells per diameter (CLI): error against tolerance")
    study.plot(tol, OUT / "study_lbm_tolerance.png")
    lines = head + [
        f"One sphere in a periodic cube (solid fraction c = {SC_FRACTION}) against Zick & Homsy "
        f"(1982), J. Fluid Mech. 115, 13-26, Table 2: K = {ZICK_HOMSY_SC[SC_FRACTION]}, "
        f"k = L^3 / (6 pi a K) = {k_ref:.5g} m2 for L = {SC_SIDE * 1e6:g} um. Solver `lbm`, TRT, "
        "tau = 1.5, one thread; error = |k / k_ref - 1|; wall time = the solver's. Half-way "
        "bounce-back puts walls on the staircase of cells, CLI interpolates where the sphere is. "
        "The solver generates a kernel for each grid size: the first run at a size in a process "
        "pays its compilation, or its loading from numba's disk cache after the first time ever "
        "(the `first run at this size` column, a two-step run made before the timed one); the "
        "wall time is what every later run at that size costs.",
        "", "### Against cells per sphere diameter (tolerance 1e-6)", "",
        *table(res, [("permeability", "k (m2)", ".5g"), ("cells_across", "cells across", ".0f"),
                     ("steps", "steps", ".0f"), ("compile_time", "first run at this size (s)", ".3g")]),
        "", *summary_block(res), "", "![LBM error against resolution](benchmarks/study_lbm_resolution.png)",
        "", f"### Against the convergence tolerance ({d_tol} cells per diameter, CLI)", "",
        *table(tol, [("permeability", "k (m2)", ".6g"), ("steps", "steps", ".0f")]),
        "", *summary_block(tol),
        "", "The error cannot fall below the discretisation error of the grid (the last rows): a "
        "tighter tolerance than needed to reach it only costs steps.",
        "", "![LBM error against tolerance](benchmarks/study_lbm_tolerance.png)", ""]
    return "\n".join(lines)


# --- thermal: time step, explicit against implicit -----------------------------------------
THERMAL_EFFECTS = ("laser", "conduction", "convection")
THERMAL_REFERENCE_DT = 2.5e-8  # s, Crank-Nicolson


@functools.lru_cache(maxsize=None)
def thermal_bed(scale: float = 0.2):
    from porosim_thermal.beds import section52_bed
    return section52_bed(scale)


@functools.lru_cache(maxsize=None)
def thermal_reference(scale: float = 0.2) -> tuple[np.ndarray, float, float]:
    ds = porosim.solver("thermal", integrator="crank-nicolson", dt=THERMAL_REFERENCE_DT).run(
        thermal_bed(scale), THERMAL_EFFECTS)
    return ds["temperature"].values, float(ds["stability_limit"]), float(ds["monotone_limit"])


def thermal_case(dt: float, integrator: str, seed: int = 0, scale: float = 0.2) -> dict:
    """Largest temperature error over spheres and output times, as a fraction of the
    reference's largest temperature rise."""
    ref, _, _ = thermal_reference(scale)
    ds = porosim.solver("thermal", integrator=integrator, dt=dt).run(thermal_bed(scale), THERMAL_EFFECTS)
    T = ds["temperature"].values
    ambient = float(ds["temperature"].values[0].min())
    err = float(np.max(np.abs(T - ref)) / (ref.max() - ambient))
    # the cost that dt changes is the time integration; set-up (contact graph, assembly) is
    # the same at every dt (its time is kept as solver_time)
    return {"temperature_error": (err, "1", "largest temperature error / largest rise"),
            "peak_temperature": (float(T.max()), "K"), "steps": float(ds["steps"]),
            "solver_time": (float(ds.attrs["wall_time"]), "s"), "wall_time": float(ds["integrator_wall_time"])}


def section_thermal(quick: bool, resume: bool) -> str:
    why = available("solvers", "thermal")
    head = ["## Laser heating: temperature error against the time step", ""]
    if why:
        return "\n".join(head + [f"*{why}: this study runs once it is installed.*", ""])
    from matplotlib.figure import Figure
    ref, stability, monotone = thermal_reference()
    us = 1e-6
    dts = (0.5, 2, 8, 24) if quick else (0.25, 0.5, 1, 2, 4, 8, 16, 24, 48)
    integrators = ["explicit", "backward-euler", "crank-nicolson"]
    ds = run_sweep("thermal_dt", thermal_case, {"dt": {"values": [v * us for v in dts], "units": "s",
                                               "long_name": "time step"},
                                        "integrator": integrators},
                   reference=0.0, error="absolute", target="temperature_error", warmup=True,
                   resume=resume, repeat=3, title="thermal, 392-sphere bed: error against time step")
    fig = Figure(figsize=(13, 5.2), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    study.plot(ds, ax=ax1, title="error against wall time (points labelled by dt, s)")
    for integ in integrators:
        e = ds["error"].sel(integrator=integ).max("seed")
        ok = np.isfinite(e.values)
        ax2.loglog(ds["dt"].values[ok], e.values[ok], "o-", label=integ)
    for x, label, ls in ((stability, "explicit stability limit", "-"), (monotone, "monotone limit", ":")):
        ax2.axvline(x, color="k", ls=ls, lw=1)
        ax2.annotate(f"{label}\n{x / us:.3g} us", (x, 0.6), xycoords=("data", "axes fraction"),
                     fontsize=8, rotation=90, ha="right")
    ax2.axhline(TARGET, color="0.5", ls="--", lw=1)
    ax2.set_xlabel("time step (s)")
    ax2.set_ylabel("largest temperature error / largest rise")
    ax2.set_title("error against time step")
    ax2.grid(True, which="both", alpha=0.2)
    ax2.legend(fontsize=8)
    fig.savefig(OUT / "study_thermal_dt.png", dpi=110)
    lines = head + [
        f"Bed: `porosim_thermal.beds.section52_bed(0.2)`, {len(thermal_bed())} spheres (two layers, "
        "Weibull radii of the paper), effects laser + conduction + convection, the Section 5.2 "
        "square path at 1 m/s. Reference: Crank-Nicolson with dt = "
        f"{THERMAL_REFERENCE_DT / us:g} us. Error: the largest |T - T_ref| over spheres and the 51 "
        "output times, divided by the largest temperature rise of the reference. Explicit "
        f"Euler is stable below {stability / us:.3g} us (2 / lambda_max) and monotone below "
        f"{monotone / us:.3g} us; the solver refuses larger explicit steps (those cases are "
        "recorded as failed). Wall time: the time integration (`integrator_wall_time`), the part "
        "the step changes; the whole solver run (set-up included) is the `solver` column.", "",
        *table(ds, [("temperature_error", "T error / rise", ".3g"), ("peak_temperature", "peak T (K)", ".5g"),
                    ("steps", "steps", ".0f"), ("solver_time", "solver (s)", ".3g")], percent=True),
        "", *summary_block(ds), "", "![thermal error against time step](benchmarks/study_thermal_dt.png)", ""]
    return "\n".join(lines)


# --- packers: fidelity against contact (3drsp) and rho (grid-compact) ---------------------
def section_packers(quick: bool, resume: bool) -> str:
    import scipy.stats
    um = units.um
    lines = ["## Packers: fidelity against the contact parameter and the gap bound", ""]
    why = available("packers", "3drsp-method2")
    lines += ["### 3drsp-method2: contact parameter", ""]
    if why:
        lines += [f"*{why}: this study runs once it is installed.*", ""]
    else:
        side = 200 * um if quick else 300 * um
        law = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7 * um))
        case = study.PackerCase("3drsp-method2", porosim.domain("box", lengths=(side,) * 3), law,
                                outputs=("volume_fraction", "ks_distance", "coordination", "spheres"))
        contacts = (0.05, 0.2) if quick else (0.02, 0.05, 0.1, 0.2, 0.4)
        ds = run_sweep("3drsp_contact", case, {"contact": list(contacts)}, seeds=2 if quick else 3,
                       reference={"contact": min(contacts)}, target="volume_fraction", warmup=True, resume=resume,
                       repeat=2, title="3drsp-method2: fill fraction against contact")
        study.plot(ds, OUT / "study_3drsp_contact.png")
        lines += [f"Box of side {side / um:g} um (walls), the paper's Weibull radii (k = 3.55, "
                  "lambda = 15.7 um), defaults otherwise (face_goal 1, body_goal 0.9, parent 0.5). "
                  "Error: relative difference of the fill fraction from the smallest contact "
                  f"({min(contacts)}) with the same seed. KS: Kolmogorov-Smirnov distance of the "
                  "placed radii from the law; coordination with the packing's own contact tolerance.",
                  "", *table(ds, [("volume_fraction", "fill fraction", ".4f"), ("ks_distance", "KS", ".3f"),
                                  ("coordination", "coordination", ".2f"), ("spheres", "spheres", ".0f")]),
                  "", *summary_block(ds), ""]
        if float(ds["error"].max()) == 0.0:
            z = ds["coordination"].mean("seed")
            w = ds["wall_time"].mean("seed")
            lines += [f"The fill fraction is the same at every contact value: here contact only "
                      "decides which spheres count as touching, so the mean coordination goes from "
                      f"{float(z[0]):.2f} to {float(z[-1]):.2f}; the mean wall times lie between "
                      f"{float(w.min()):.3g} and {float(w.max()):.3g} s.", ""]
        lines += ["![3drsp fidelity against contact](benchmarks/study_3drsp_contact.png)", ""]
    why = available("packers", "grid-compact")
    lines += ["### grid-compact: gap bound rho", ""]
    if why:
        lines += [f"*{why}: this study runs once it is installed.*", ""]
    else:
        side = 1.5e-3 if quick else 2.5e-3
        case = study.PackerCase("grid-compact", porosim.domain("box", lengths=(side,) * 3),
                                porosim.distribution("uniform", low=40 * um, high=60 * um),
                                outputs=("volume_fraction", "ks_distance", "spheres"))
        rhos = (0.01, 0.1, 1.0) if quick else (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
        ds = run_sweep("grid_compact_rho", case, {"rho": list(rhos)}, seeds=2 if quick else 3,
                       reference={"rho": min(rhos)}, target="volume_fraction", warmup=True, resume=resume,
                       repeat=3, title="grid-compact: compact fraction against rho")
        study.plot(ds, OUT / "study_grid_compact_rho.png")
        lines += [f"Box of side {side * 1e3:g} mm (walls), radii uniform on [40, 60] um, no target "
                  "fraction (the compact bed itself), defaults otherwise. rho is the gap bound of "
                  "the compaction (Algorithm 2) in mean radii. Error: relative difference of the "
                  f"fill fraction from the smallest rho ({min(rhos)}) with the same seed.",
                  "", *table(ds, [("volume_fraction", "fill fraction", ".4f"), ("ks_distance", "KS", ".3f"),
                                  ("spheres", "spheres", ".0f")]),
                  "", *summary_block(ds), "", "![grid-compact fidelity against rho](benchmarks/study_grid_compact_rho.png)", ""]
    return "\n".join(lines)


# --- the page -------------------------------------------------------------------------------
def machine() -> str:
    import numba
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.machine()}, "
            f"{os.cpu_count()} logical cores (load average {load:.1f}), Python {platform.python_version()}, "
            f"numpy {np.__version__}, numba {numba.__version__}, porosim {porosim.__version__}")


INTRO = """# Accuracy and its cost

Generated by `benchmarks/study_accuracy.py` — never edit by hand; re-run the script.
Every numerical knob that trades accuracy for time is swept with `porosim.study.sweep`, and
each figure plots the error against the wall time on log-log axes, with the knob's values
beside the points: the accuracy-cost curve. The marker is the worst seed, the bar reaches
down to the best; the dashed line is the 1 % target, and the ringed point of each curve is
the cheapest setting that reaches it, named in the curve's legend. The machine has 2 cores
shared with other jobs, so wall times move from run to run: each study warms up first (JIT
compilation is not counted) and keeps the shortest of two or three runs of every case.

Run your own study the same way, in this process or on a Dask cluster:

```python
import porosim
ds = porosim.study.sweep(porosim.study.SolverCase("lbm", "bed.nc", outputs=["permeability"]),
                         knobs={"resolution": [32, 48, 64, 96]},
                         reference={"resolution": 96},        # you name the finest setting
                         path="lbm_study.nc", client=None)    # or client="local" / "tcp://host:8786"
porosim.study.plot(ds, "lbm_study.png"); print(porosim.study.summary(ds))
```

or `porosim sweep STUDY.toml` (see `tutorials/study_sweep.py`).
"""


def build_page(stamp: str) -> Path:
    parts = [INTRO, f"Last run: {stamp}.", ""]
    for name in SECTIONS:
        frag = OUT / f"study_{name}.txt"
        parts.append(frag.read_text() if frag.exists() else f"## {name}\n\n*not run yet.*\n")
    PAGE.write_text("\n".join(parts).rstrip() + "\n")
    return PAGE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer settings (a smoke run)")
    ap.add_argument("--resume", action="store_true", help="reuse finished cases of earlier runs")
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated subset of {SECTIONS}")
    args = ap.parse_args()
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = set(only) - set(SECTIONS)
    if bad:
        ap.error(f"--only: unknown section(s) {sorted(bad)}; choose from {SECTIONS}")
    OUT.mkdir(parents=True, exist_ok=True)
    run = {"lbm": section_lbm, "thermal": section_thermal, "packers": section_packers}
    for name in only:
        start = time.perf_counter()
        try:
            text = run[name](args.quick, args.resume)
        except Exception as exc:  # one broken study must not hide the others
            import traceback
            traceback.print_exc()
            text = f"## {name}\n\n*this study failed: {type(exc).__name__}: {exc}*\n"
        took = time.perf_counter() - start
        text = text.rstrip() + f"\n\n*Study run time {took:.0f} s{' (--quick)' if args.quick else ''}.*\n"
        (OUT / f"study_{name}.txt").write_text(text)
        print(f"== {name}: {took:.1f} s", flush=True)
    print(f"wrote {build_page(machine())}")


if __name__ == "__main__":
    main()
