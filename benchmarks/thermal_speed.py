"""Speed of the thermal solver: the Section 5.2 print, 100 000 spheres x 10 000 steps, and
sphere-steps per second of each integrator. Writes docs/benchmarks/thermal.md (speed part)
and the Figure 7 / 8 look-alikes docs/benchmarks/thermal_print_*.png.

    .venv/bin/python benchmarks/thermal_speed.py            # full
    POROSIM_QUICK=1 .venv/bin/python benchmarks/thermal_speed.py   # small sizes (seconds)
    .venv/bin/python benchmarks/thermal_speed.py --figures-only    # only the two PNGs

The bed: ``porosim.packer("3drsp-method2")`` with the paper's parameters when that packer is
installed; otherwise a two-layer lattice bed with the paper's Weibull radii (truncated to
the lattice window) and the paper's extent (2545 x 2545 x ~51 um, r_avg ~ 14 um), built with
numpy by :func:`porosim_thermal.beds.section52_bed`.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import porosim
from porosim_thermal import raster
from porosim_thermal.beds import lattice_bed, section52_bed
from porosim_thermal.solver import section52_path
from thermal_report import write_section

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "benchmarks"
QUICK = bool(os.environ.get("POROSIM_QUICK"))
EFFECTS = ["laser", "conduction", "convection", "bonding"]


def make_bed():
    """The Section 5.2 bed and a description of where it came from."""
    if QUICK:
        return section52_bed(0.3), "two-layer lattice bed (numpy), 0.3 x the paper's extent"
    if "3drsp-method2" in porosim.available("packers"):
        try:
            from scipy import stats
            rbar = 14.14e-6
            L = 30 * rbar
            box = porosim.domain("box", lengths=(6 * L, 6 * L, 0.12 * L))
            law = porosim.distribution(stats.weibull_min(3.55, scale=15.7e-6))
            t = time.perf_counter()
            p = porosim.packer("3drsp-method2", face_goal=1.0, body_goal=0.9, contact=0.1,
                               parent=0.5, bricks=(6, 6, 1)).pack(box, law, seed=0)
            return p, f"porosim 3drsp-method2 (6 x 6 x 1 bricks, packed in {time.perf_counter() - t:.1f} s)"
        except Exception as exc:  # the packer may still be in development
            print(f"3drsp-method2 failed ({type(exc).__name__}: {exc}); using the lattice bed", file=sys.stderr)
    return section52_bed(), "two-layer lattice bed (numpy) of the paper's extent and Weibull radii"


def pass_times(path):
    """Mid-times of the second and of the last scan line (beam on)."""
    on = np.flatnonzero(path.seg_on)
    mid = 0.5 * (path.t0 + path.t1)
    return float(mid[on[1]]), float(mid[on[-1]])


def print_run(bed, integrator):
    path = section52_path(bed.domain)
    t2, tl = pass_times(path)
    times = np.unique(np.concatenate([np.linspace(0, path.end_time, 21), [t2, tl]]))
    s = porosim.solver("thermal", path=path, integrator=integrator, output_times=times)
    t = time.perf_counter()
    c = time.process_time()
    ds = s.run(bed, EFFECTS)
    wall = time.perf_counter() - t
    ds.attrs["cpu_time"] = time.process_time() - c
    return ds, wall, (t2, tl), path


def figures(bed, ds, t2, tl, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    x, y, z = (ds[c].values * 1e6 for c in ("sphere_x", "sphere_y", "sphere_z"))
    r = ds["sphere_radius"].values * 1e6
    top = z >= np.median(z)
    lo, hi = bed.domain.bounds
    c = 0.5 * (lo + hi) * 1e6
    half = 0.2 * (hi - lo)[0] * 1e6
    win = (np.abs(x - c[0]) < half) & (np.abs(y - c[1]) < half)
    fig, axes = plt.subplots(1, 3, figsize=(16.5, 4.8))
    fig.subplots_adjust(wspace=0.32)
    ax = axes[0]
    ax.plot(path.points[:, 0] * 1e6, path.points[:, 1] * 1e6, "-", lw=0.8, color="k")
    on = np.flatnonzero(path.seg_on)
    for k in on:
        ax.plot([path.p0[k, 0] * 1e6, path.p1[k, 0] * 1e6], [path.p0[k, 1] * 1e6, path.p1[k, 1] * 1e6], "r-", lw=1.5)
    ax.set_title("(b) beam path (red: on)")
    ax.set_aspect("equal")
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    vmax = float(ds["temperature"].max())
    for ax, tt, lab in ((axes[1], t2, "(c) second pass"), (axes[2], tl, "(d) final pass")):
        T = ds["temperature"].sel(time=tt, method="nearest").values
        sel = win & top
        sc = ax.scatter(x[sel], y[sel], s=(r[sel] / r.max()) ** 2 * 30, c=T[sel], cmap="inferno",
                        vmin=300, vmax=vmax)
        bx, by = path.position([tt])[0] * 1e6
        ax.add_patch(plt.Circle((bx, by), 50, fill=False, color="c", lw=1))
        ax.set_title(f"{lab}, t = {tt * 1e3:.2f} ms (top layer)")
        ax.set_aspect("equal")
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
    fig.colorbar(sc, ax=axes[1:], label="temperature (K)")
    for ax in axes:
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
    fig.savefig(OUT / "thermal_print_temperature.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    bonded = ds["bonded"].values.astype(bool)
    ax = axes[0]
    ax.scatter(x[win & ~bonded], y[win & ~bonded], s=4, c="0.8")
    ax.scatter(x[bonded], y[bonded], s=(r[bonded] / r.max()) ** 2 * 30, c=ds["first_bond_time"].values[bonded] * 1e3,
               cmap="viridis")
    ax.set_title(f"(a) bonded spheres: {int(bonded.sum())} (colour: first bond, ms)")
    ax = axes[1]
    bi, bj = ds["bond_i"].values, ds["bond_j"].values
    segs = np.stack([np.column_stack([x[bi], y[bi]]), np.column_stack([x[bj], y[bj]])], axis=1)
    ax.add_collection(LineCollection(segs, colors="k", linewidths=0.6))
    ax.set_title(f"(b) bond graph, top view: {len(bi)} bonds")
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
    fig.savefig(OUT / "thermal_print_bonds.png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def big_run(n_spheres, n_steps, integrator):
    side = int(np.sqrt(n_spheres / 2))
    p = lattice_bed(side, side, 2, spacing=28.28e-6,
                    radii=lambda n, rng: rng.uniform(0.65, 1.0, n) * 14.14e-6, jitter=0.5)
    lo, hi = p.domain.bounds
    path = raster(0.5 * (lo + hi)[:2], 0.4 * (hi - lo)[0], 5e-5, 1.0)
    probe = porosim.solver("thermal", integrator="explicit", duration=1e-7).run(p, ["conduction", "convection"])
    mono = float(probe["monotone_limit"])
    dt = 0.9 * mono if integrator == "explicit" else 10 * mono
    s = porosim.solver("thermal", integrator=integrator, path=path, duration=n_steps * dt, dt=dt,
                       output_times=11)
    t = time.perf_counter()
    ds = s.run(p, EFFECTS)
    wall = time.perf_counter() - t
    bound = matvec_bound(p, int(ds["steps"])) if integrator == "explicit" else math.nan
    return {"spheres": len(p), "steps": int(ds["steps"]), "integrator": integrator, "dt": dt,
            "bound": bound,
            "wall": wall, "integration": float(ds["integrator_wall_time"]),
            "psps": len(p) * int(ds["steps"]) / float(ds["integrator_wall_time"]), "cpu": float(ds["integrator_cpu_time"]),
            "peak": float(ds["max_temperature"]), "linear_solver": ds.attrs.get("linear_solver", "none"),
            "cg_iterations": int(ds.attrs.get("cg_iterations", 0))}


def matvec_bound(p, steps, reps=200):
    """CPU time (s) of ``steps`` sparse mat-vecs with the bed's conduction matrix (scipy CSR,
    both directions and the diagonal), measured now: the floor of any explicit step, which
    reads the same matrix once."""
    import scipy.sparse as sp
    i, j, _ = p.contact_pairs(p.info["contact_tolerance"])
    n = len(p)
    k = np.ones(len(i))
    W = sp.coo_matrix((np.concatenate([k, k]), (np.concatenate([i, j]), np.concatenate([j, i]))), (n, n))
    A = (W + sp.eye(n)).tocsr()
    x = np.ones(n)
    A @ x
    c = time.process_time()
    for _ in range(reps):
        A @ x
    return (time.process_time() - c) / reps * steps


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    bed, origin = make_bed()
    if "--figures-only" in sys.argv:
        ds, wall, (t2, tl), path = print_run(bed, "backward-euler")
        figures(bed, ds, t2, tl, path)
        return
    ncont = len(bed.contact_pairs()[0])
    rows = []
    keep = None
    for integ in ("backward-euler", "crank-nicolson", "explicit"):
        if integ != "explicit":
            print_run(bed, integ)  # warm-up (numba cache load)
        ds, wall, (t2, tl), path = print_run(bed, integ)
        rows.append((integ, wall, ds))
        if integ == "backward-euler":
            keep = (ds, t2, tl, path)
        print(f"print {integ}: {wall:.2f} s, {int(ds['steps'])} steps, peak {float(ds['max_temperature']):.0f} K, "
              f"{ds.sizes['bond']} bonds", flush=True)
    figures(bed, *keep)
    n_big, s_big = (20_000, 1_000) if QUICK else (100_000, 10_000)
    big = [big_run(n_big, s_big, "explicit")]
    print(big[-1], flush=True)
    n_imp = 500 if QUICK else 1_000
    for integ in ("backward-euler", "crank-nicolson"):
        big.append(big_run(n_big, n_imp, integ))
        print(big[-1], flush=True)
    lines = ["## Speed", "",
             f"Produced by `benchmarks/thermal_speed.py`{' (POROSIM_QUICK)' if QUICK else ''} on "
             f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. The machine is shared (load average "
             f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores when this ran): wall times move from run to run; "
             "CPU time is this process's own.", "",
             "### Section 5.2 print (laser, conduction, convection, bonding)", "",
             f"Bed: {origin}; {len(bed)} spheres, {ncont} contacts, mean radius "
             f"{bed.radii.mean() * 1e6:.2f} um, domain {' x '.join(f'{v * 1e6:.0f}' for v in bed.domain.lengths)} um. "
             "Beam: serpentine raster of a square of side 0.2 x the bed width in the middle, hatch 50 um, "
             "1 m/s, paper constants, default step r_l / (10 v) = 5 us for the implicit integrators; "
             "explicit Euler (the paper's scheme) at 0.9 x the bed's monotone limit.", "",
             "| integrator | wall time (s) | CPU time (s) | steps | sphere-steps/s (wall) | peak T (K) | bonds | bonded fraction |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for integ, wall, ds in rows:
        lines.append(f"| {integ} | {wall:.2f} | {ds.attrs['cpu_time']:.2f} | {int(ds['steps'])} | "
                     f"{float(ds['particle_steps_per_second']):.3g} | "
                     f"{float(ds['max_temperature']):.0f} | {ds.sizes['bond']} | {float(ds['bonded_fraction'][-1]):.4f} |")
    lines += ["", "Target: under 10 s on one core. Figures (like the paper's Figures 7 and 8):", "",
              "![temperature maps](thermal_print_temperature.png)", "",
              "![bonds](thermal_print_bonds.png)", "",
              f"### {n_big} spheres (two-layer lattice bed)", "",
              "Explicit at 0.9 x the monotone limit; implicit at 10 x it, linear solver chosen by "
              "`linear_solver=\"auto\"`.", "",
              "| integrator | linear solver | spheres | steps | dt (s) | wall time (s) | integration wall (s) "
              "| integration CPU (s) | CPU per step (ms) | per step / explicit's | sparse mat-vec bound (CPU s) "
              "| bound / integration CPU | sphere-steps/s (wall) | sphere-steps/s (CPU) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    per_step_explicit = big[0]["cpu"] / max(big[0]["steps"], 1)
    for b in big:
        ls = b["linear_solver"] + (f" ({b['cg_iterations'] / max(b['steps'], 1):.0f} it/step)" if b["cg_iterations"] else "")
        per = b["cpu"] / max(b["steps"], 1)
        bound = "" if math.isnan(b["bound"]) else f"{b['bound']:.1f}"
        frac = "" if math.isnan(b["bound"]) else f"{b['bound'] / b['cpu']:.2f}"
        lines.append(f"| {b['integrator']} | {ls} | {b['spheres']} | {b['steps']} | {b['dt']:.3g} | {b['wall']:.1f} | "
                     f"{b['integration']:.1f} | {b['cpu']:.1f} | {per * 1e3:.2f} | {per / per_step_explicit:.1f} | "
                     f"{bound} | {frac} | {b['psps']:.3g} | "
                     f"{b['spheres'] * b['steps'] / max(b['cpu'], 1e-9):.3g} |")
    e = big[0]
    lines += ["", f"Explicit: {e['spheres']} spheres x {e['steps']} steps in {e['integration']:.1f} s wall, "
              f"{e['cpu']:.1f} s CPU (target 10 s: {'met' if e['integration'] < 10 else 'missed'} in wall time, "
              f"{'met' if e['cpu'] < 10 else 'missed'} in CPU time); the bound is {e['bound']:.1f} s of "
              f"scipy CSR mat-vecs of the same matrix, measured in the same run, so the step runs at "
              f"{e['bound'] / e['cpu']:.2f} of it, on one thread (`threads=1`, the default; two threads: "
              "docs/benchmarks/thermal_threads.md, `benchmarks/thermal_threads.py`). Wall time is CPU time plus the time waiting for a core "
              f"on this shared machine (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end).",
              "", "Implicit integrators: CPU per step against the explicit step in the column \"per step / "
              "explicit's\"; they take steps 10 x longer (an explicit step is bound by stability, an "
              "implicit one by accuracy), so per simulated second they cost the ratio divided by 10."]
    lines += [""]
    write_section("speed", "\n".join(lines))
    (OUT / "thermal_speed.json").write_text(json.dumps({"print": [(i, w) for i, w, _ in rows], "big": big}, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
