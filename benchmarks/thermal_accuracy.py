"""Accuracy and its cost: temperature error against time step and wall time, explicit Euler
against backward Euler and Crank–Nicolson, with the explicit limits marked. Writes the
accuracy section of docs/benchmarks/thermal.md and docs/benchmarks/thermal_accuracy.png.

    .venv/bin/python benchmarks/thermal_accuracy.py
    POROSIM_QUICK=1 .venv/bin/python benchmarks/thermal_accuracy.py
"""

from __future__ import annotations

import os
import time

import numpy as np

import porosim
from porosim.errors import ConvergenceError
from porosim_thermal import LaserPath
from porosim_thermal.beds import lattice_bed
from thermal_report import OUT, write_section

QUICK = bool(os.environ.get("POROSIM_QUICK"))
EFFECTS = ["laser", "conduction", "convection"]


def bed():
    """A stiff bed: touching 20 um spheres on a two-layer lattice, and small satellites
    (radius 2-5 um) sitting on 10 % of the top spheres. The satellites set the explicit
    limit (it falls as r_min^3) but hardly matter for the bed's temperatures."""
    side = 8 if QUICK else 16
    base = lattice_bed(side, side, 2, spacing=40e-6, seed=1)
    rng = np.random.default_rng(2)
    top = np.flatnonzero(base.positions[:, 2] > base.positions[:, 2].mean())
    host = rng.choice(top, max(2, len(top) // 10), replace=False)
    rs = rng.uniform(2e-6, 5e-6, len(host))
    sat = base.positions[host] + np.column_stack([np.zeros((len(host), 2)), base.radii[host] + rs])
    pos = np.vstack([base.positions, sat])
    rad = np.concatenate([base.radii, rs])
    lo, hi = base.domain.bounds
    box = porosim.domain("box", lengths=(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2] + 12e-6))
    return porosim.Packing(positions=pos, radii=rad, domain=box, info={"contact_tolerance": 1e-11})


def run(p, path, duration, integrator, dt, times):
    s = porosim.solver("thermal", path=path, duration=duration, dt=dt, integrator=integrator,
                       output_times=times)
    t = time.perf_counter()
    ds = s.run(p, EFFECTS)
    return ds["temperature"].values, time.perf_counter() - t, ds




def main():
    p = bed()
    lo, hi = p.domain.bounds
    c = 0.5 * (lo + hi)
    path = LaserPath([[lo[0] + 20e-6, c[1]], [hi[0] - 20e-6, c[1]]], speed=1.0)
    duration = path.end_time * 1.3
    times = np.linspace(0, duration, 41)
    probe = porosim.solver("thermal", duration=1e-7, integrator="explicit").run(p, ["conduction", "convection"])
    stab, mono = float(probe["stability_limit"]), float(probe["monotone_limit"])
    ref_dt = mono / 8
    Tref, _, dref = run(p, path, duration, "crank-nicolson", ref_dt, times)
    peak_ref = dref["peak_temperature"].values
    scale = Tref.max() - 300.0
    factors = np.array([1 / 4, 1 / 2, 1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024])
    if QUICK:
        factors = factors[::3]
    rows = []
    for integ in ("explicit", "backward-euler", "crank-nicolson"):
        for f in factors:
            dt = f * mono
            if integ == "explicit" and dt > stab:
                continue
            T, wall, ds = run(p, path, duration, integ, dt, times)
            err = float(np.abs(T - Tref).max() / scale)
            perr = float(np.abs(ds["peak_temperature"].values - peak_ref).max() / scale)
            rows.append((integ, dt, err, wall, int(ds["steps"]), perr))
            print(f"{integ:15s} dt={dt:.3e} err={err:.3e} wall={wall:.3f}", flush=True)
    # explicit just above the stability limit: it diverges (run without the guard)
    from porosim_thermal._driver import Physics, integrate
    from porosim_thermal.assembly import Network
    from porosim_thermal.source import beam_source
    i, j, _ = p.contact_pairs()
    C = 4 / 3 * np.pi * 8000 * 500 * p.radii ** 3
    rbar = p.radii.mean()
    net = Network(C, np.pi * 0.262 * rbar / 2, i, j, np.pi * 15 * rbar / 2, True, 300.0)
    src = beam_source(path, p.positions, p.radii, laser_power=100.0, laser_radius=50e-6)
    try:
        r = integrate(net, src, Physics(), np.full(len(p), 300.0), duration=3000 * 1.05 * stab,
                      dt=1.05 * stab, integrator="explicit", output_times=[3000 * 1.05 * stab],
                      check_limit=False)
        blow = f"largest |T| = {float(np.abs(r.final).max()):.3g} K"
    except ConvergenceError:
        blow = "temperatures overflow to non-finite values (ConvergenceError)"
    print(f"explicit at 1.05 x stability limit, 3000 steps: {blow}")

    # the same implicit schemes with a point-sampled source (the beam power at each step's
    # midpoint, held over the step) and no alignment of the beam's on/off times with steps
    from porosim_thermal.source import Source
    for integ in ("backward-euler", "crank-nicolson"):
        for f in factors[factors >= 1]:
            n = int(np.ceil(duration / (f * mono)))
            h = duration / n
            a = np.ceil(src.iv_in / h - 0.5) * h
            b = (np.floor(src.iv_out / h - 0.5) + 1) * h
            keep = b > a
            ps = Source(src.iv_part[keep], a[keep], b[keep], src.coef, src.Gt, src.Gv, False, np.zeros(0))
            order = np.argsort(ps.iv_in, kind="stable")
            ps.iv_part, ps.iv_in, ps.iv_out = ps.iv_part[order], ps.iv_in[order], ps.iv_out[order]
            t = time.perf_counter()
            r = integrate(net, ps, Physics(), np.full(len(p), 300.0), duration=duration, dt=h,
                          integrator=integ, output_times=times)
            wall = time.perf_counter() - t
            err = float(np.abs(r.temperature - Tref).max() / scale)
            perr = float(np.abs(r.peak - peak_ref).max() / scale)
            rows.append((integ + " (point-sampled)", h, err, wall, int(r.info["steps"]), perr))
            print(f"{integ} point-sampled dt={h:.3e} err={err:.3e}", flush=True)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for integ, mk in (("explicit", "o-"), ("backward-euler", "s-"), ("crank-nicolson", "^-"),
                      ("backward-euler (point-sampled)", "s:"), ("crank-nicolson (point-sampled)", "^:")):
        sel = [r for r in rows if r[0] == integ]
        a1.loglog([r[1] for r in sel], [r[2] for r in sel], mk, label=integ)
        a2.loglog([r[3] for r in sel], [r[2] for r in sel], mk, label=integ)
    a1.axvline(mono, color="g", ls="--", label=f"monotone limit {mono:.2e} s")
    a1.axvline(stab, color="r", ls="--", label=f"stability limit {stab:.2e} s")
    a1.set_xlabel("time step dt (s)")
    a1.set_ylabel("max |T - T_ref| / (T_ref,max - T_R)")
    a1.set_title("error against time step")
    a1.legend(fontsize=8)
    a2.set_xlabel("wall time (s)")
    a2.set_ylabel("relative error")
    a2.set_title("error against cost")
    a2.legend(fontsize=8)
    fig.savefig(OUT / "thermal_accuracy.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    lines = ["## Accuracy and its cost", "",
             f"Bed: two-layer lattice of touching 20 um spheres with 2-5 um satellites on 10 % of the top ones "
             f"({len(p)} spheres, {len(i)} contacts); one beam line "
             f"across the middle at 1 m/s; paper constants; laser, conduction, convection. "
             f"Reference: Crank–Nicolson at dt = monotone limit / 8 = {ref_dt:.3g} s. Error: largest "
             "temperature difference over all spheres and 41 output times, relative to the peak rise.", "",
             f"Explicit limits of this bed: stability 2/lambda_max = {stab:.3g} s, monotone (maximum "
             f"principle) {mono:.3g} s. Explicit Euler at 1.05 x the stability limit (guard off) for 3000 "
             f"steps: {blow}; porosim refuses such a step.", "",
             "![error against dt and wall time](thermal_accuracy.png)", "",
             "| integrator | dt (s) | dt / monotone limit | steps | error (all T) | error (peak T) | wall time (s) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for integ, dt, err, wall, steps, perr in rows:
        lines.append(f"| {integ} | {dt:.3g} | {dt / mono:.3g} | {steps} | {err:.3g} | {perr:.3g} | {wall:.3f} |")
    best = []
    for integ in ("explicit", "backward-euler", "crank-nicolson", "backward-euler (point-sampled)",
                  "crank-nicolson (point-sampled)"):
        ok = [r for r in rows if r[0] == integ and r[2] <= 0.01]
        if ok:
            b = max(ok, key=lambda r: r[1])
            best.append(f"{integ} up to dt = {b[1]:.3g} s ({b[1] / mono:.3g} x the monotone limit, {b[3]:.3f} s)")
    gains = []
    for integ in ("backward-euler", "crank-nicolson"):
        ex = [(r[1], r[2]) for r in rows if r[0] == integ]
        for r in rows:
            if r[0] == integ + " (point-sampled)":
                dt_e, err_e = min(ex, key=lambda q: abs(np.log(q[0] / r[1])))
                if abs(np.log(dt_e / r[1])) < 0.05 and r[1] <= 20 * mono:
                    gains.append(r[2] / err_e)
    gain = (f"Up to 16 x the monotone limit, the exact step-integrated source with aligned on/off times "
            f"is {min(gains):.1f} to {max(gains):.1f} times more accurate than point sampling at the same step."
            if gains else "")
    lines += ["", "Largest step with at most 1 % error (all temperatures): " + ("; ".join(best) or "none") + ".",
              "", gain,
              "", "Backward Euler and Crank–Nicolson stay stable and bounded at any step; the beam switching "
              "each sphere on and off (a discontinuous source) limits their accuracy, not stability, so "
              "for per-cent temperatures the step must still resolve the beam's passage over a sphere.", ""]
    write_section("accuracy", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
