"""porosim's ``rsa`` packer against packlab's C++ RSA, side by side, in one run.

Both pack the same box with the same radius law to the same target volume fraction with
the same budget of consecutive failed insertions (100 000, as in issue 14), each case
``--repeats`` times with different seeds; the table gives the median wall time, spheres
per second and attempts per second, and checks every packing for overlaps (cKDTree).
porosim's numba kernels are compiled (and cached) before the timed runs; the compile time
is reported apart.

packlab is a benchmark-only dependency: ``.venv/bin/pip install packlab``. Without it the
script still times porosim and says packlab is missing. It installs nothing itself.

Usage::

    .venv/bin/python benchmarks/rsa_vs_packlab.py [--repeats 3] [--quick] [--out docs/benchmarks/rsa.md]
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import scipy.stats

import porosim
from porosim import units

try:  # benchmark-only dependency
    from PackLab import monte_carlo as _plmc
    from PackLab import samplers as _plsamplers
    from TypedUnit.units import ureg as _ureg
    import PackLab as _packlab
    PACKLAB = getattr(_packlab, "__version__", "?")
except ImportError:  # pragma: no cover - depends on the environment
    PACKLAB = None

MAX_FAILURES = 100_000
UM = units.um

#: name, box side (m), periodic, radius law, target. Laws: ("constant", r),
#: ("uniform", lo, hi), ("lognormal", median, geometric std, clip): the last one with a new
#: radius after each failure (porosim redraw_radius=True, packlab
#: enforce_radii_distribution=False), the others keep the radius until it is placed.
LOGN = ("lognormal", 10 * UM, 1.5, 40 * UM)
CASES = [
    ("uniform r in [8, 12] um, walls (issue 14)", 600 * UM, False, ("uniform", 8 * UM, 12 * UM), 0.30),
    ("monodisperse r = 10 um, walls", 1000 * UM, False, ("constant", 10 * UM), 0.30),
    ("monodisperse r = 10 um, periodic", 1000 * UM, True, ("constant", 10 * UM), 0.30),
    ("uniform r in [20, 40] um, periodic", 3000 * UM, True, ("uniform", 20 * UM, 40 * UM), 0.25),
    ("lognormal median 10 um, gsd 1.5, clip 40 um, redraw, periodic", 500 * UM, True, LOGN, 0.30),
]
QUICK = [
    ("monodisperse r = 10 um, walls", 500 * UM, False, ("constant", 10 * UM), 0.30),
    ("uniform r in [20, 40] um, periodic", 1500 * UM, True, ("uniform", 20 * UM, 40 * UM), 0.25),
    ("lognormal median 10 um, gsd 1.5, clip 40 um, redraw, periodic", 300 * UM, True, LOGN, 0.30),
]


def count_overlaps(pos, rad, side, periodic) -> int:
    box = porosim.domain("box", lengths=(side,) * 3, periodic=(periodic,) * 3)
    p = porosim.Packing(positions=pos, radii=rad, domain=box)
    # relative slack of 1e-12 of a diameter for round-off in the distance
    return int(len(p.overlaps(tolerance=1e-12 * 2 * float(rad.mean()))[0]))


def porosim_case(side, periodic, law, phi):
    """(box, radius law, rsa packer) of a case of ``CASES``."""
    box = porosim.domain("box", lengths=(side,) * 3, periodic=(periodic,) * 3)
    if law[0] == "constant":
        radii = porosim.FixedRadius(law[1])
    elif law[0] == "uniform":
        radii = porosim.distribution("uniform", low=law[1], high=law[2])
    else:
        radii = porosim.distribution(scipy.stats.lognorm(s=math.log(law[2]), scale=law[1]),
                                     high=law[3])
    packer = porosim.packer("rsa", volume_fraction=phi, max_failures=MAX_FAILURES,
                            allow_partial=True, redraw_radius=law[0] == "lognormal")
    return box, radii, packer


def run_porosim(side, periodic, law, phi, seed):
    box, radii, packer = porosim_case(side, periodic, law, phi)
    t, c = time.perf_counter(), time.process_time()
    p = packer.pack(box, radii, seed=seed)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    return dict(wall=wall, cpu=cpu, n=len(p), attempts=p.info["attempts"],
                drawn=p.info["attempts"] - p.info["skipped_attempts"],
                phi=p.info["volume_fraction_reached"], pos=p.positions, rad=p.radii,
                fixed=wall - p.info["kernel_time"], levels=p.info["level_map_at_attempt"] > 0)


def run_packlab(side, periodic, law, phi, seed):
    um = _ureg.micrometer
    s = side / UM * um
    dom = _plmc.PackingDomain(length_x=s, length_y=s, length_z=s,
                              use_periodic_boundaries=periodic)
    if law[0] == "constant":
        sampler = _plsamplers.ConstantRadiusSampler(law[1] / UM * um, bins=1)
    elif law[0] == "uniform":  # packlab draws its laws on bins; 64 between the bounds
        sampler = _plsamplers.UniformRadiusSampler(minimum_radius=law[1] / UM * um,
                                                   maximum_radius=law[2] / UM * um, bins=64)
    else:
        sampler = _plsamplers.LogNormalRadiusSampler(
            median_radius=law[1] / UM * um, geometric_standard_deviation=law[2],
            maximum_radius_clip=law[3] / UM * um, bins=64)
    opts = _plmc.RSAOptions()
    opts.random_seed = seed + 1                      # 0 means "random device" in packlab
    opts.maximum_attempts = 10**10
    opts.maximum_consecutive_rejections = MAX_FAILURES
    opts.target_packing_fraction = phi
    opts.enforce_radii_distribution = law[0] != "lognormal"
    sim = _plmc.RSASimulator(domain=dom, radius_sampler=sampler, options=opts)
    t, c = time.perf_counter(), time.process_time()
    res = sim.run()
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    cfg = sim.sphere_configuration
    pos = np.asarray(cfg.positions.to("meter").magnitude, dtype=float)
    rad = np.asarray(cfg.radii.to("meter").magnitude, dtype=float)
    st = res.statistics
    return dict(wall=wall, cpu=cpu, n=int(st.sphere_count), attempts=int(st.attempted_insertions),
                drawn=int(st.attempted_insertions), phi=float(st.packing_fraction_geometry), pos=pos, rad=rad)


def summarise(runs, side, periodic):
    wall = statistics.median(r["wall"] for r in runs)
    cpu = statistics.median(r["cpu"] for r in runs)
    n = statistics.median(r["n"] for r in runs)
    att = statistics.median(r["attempts"] for r in runs)
    drawn = statistics.median(r["drawn"] for r in runs)
    phi = statistics.median(r["phi"] for r in runs)
    ov = sum(count_overlaps(r["pos"], r["rad"], side, periodic) for r in runs)
    fixed = statistics.median(r.get("fixed", math.nan) for r in runs)
    levels = (f"{sum(r['levels'] for r in runs)}/{len(runs)}" if "levels" in runs[0] else "")
    return dict(wall=wall, cpu=cpu, n=n, attempts=att, drawn=drawn, phi=phi, rate=n / wall,
                arate=att / wall, overlaps=ov, fixed=fixed, levels=levels)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="smaller boxes (a smoke run)")
    ap.add_argument("--first", type=int, default=None, help="run only the first N cases")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1]
                                         / "docs" / "benchmarks" / "rsa.md"))
    args = ap.parse_args(argv)
    cases = QUICK if args.quick else CASES
    if args.first:
        cases = cases[:args.first]

    t = time.perf_counter()   # compile (or load from cache) the numba kernels, all paths
    import porosim_rsa.warmup
    porosim_rsa.warmup.warmup()
    warm = time.perf_counter() - t

    rows = []
    for name, side, periodic, law, phi in cases:
        # interleaved, seed by seed, so that both codes see the same load on a shared machine
        mine, peer = [], []
        for s in range(args.repeats):
            mine.append(run_porosim(side, periodic, law, phi, s))
            if PACKLAB is not None:
                peer.append(run_packlab(side, periodic, law, phi, s))
        ours = summarise(mine, side, periodic)
        theirs = summarise(peer, side, periodic) if peer else None
        rows.append((name, side, phi, ours, theirs))
        print(f"{name}: porosim {ours['wall']:.3f} s, "
              + (f"packlab {theirs['wall']:.3f} s" if theirs else "packlab missing"), flush=True)

    head = ("| case | box side | target | code | spheres | fraction reached | attempts "
            "| attempts drawn | level map built | wall time (s) | CPU time (s) "
            "| CPU per attempt (ns) | outside the kernel (s, wall) | spheres/s (wall) | overlaps "
            "| speed-up (wall, CPU) |")
    lines = [head, "|" + "---|" * 16]
    for name, side, phi, ours, theirs in rows:
        for code, r in (("porosim rsa", ours), (f"packlab {PACKLAB}", theirs)):
            if r is None:
                lines.append(f"| {name} | {side / units.mm:g} mm | {phi:g} | packlab | not installed "
                             "| | | | | | | | | | | |")
                continue
            speed = (f"{theirs['wall'] / r['wall']:.1f}x, {theirs['cpu'] / r['cpu']:.1f}x"
                     if theirs and code.startswith("porosim") else "")
            lines.append(f"| {name} | {side / units.mm:g} mm | {phi:g} | {code} | {r['n']:.0f} "
                         f"| {r['phi']:.4f} | {r['attempts']:,.0f} | {r['drawn']:,.0f} "
                         f"| {r['levels']} | {r['wall']:.3f} "
                         f"| {r['cpu']:.3f} | {r['cpu'] / max(r['attempts'], 1) * 1e9:.0f} "
                         f"| {'' if math.isnan(r['fixed']) else format(r['fixed'], '.3f')} "
                         f"| {r['rate']:,.0f} | {r['overlaps']} | {speed} |")
    table = "\n".join(lines)
    print(table)

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = f"""# RSA: porosim `rsa` against packlab (C++)

Generated by `benchmarks/rsa_vs_packlab.py{' --quick' if args.quick else ''}` on {stamp}
({platform.processor() or platform.machine()}, {os.cpu_count()} logical cores shared with other
jobs, Python {platform.python_version()}, numba {__import__('numba').__version__}).
Do not edit by hand: re-run the script.

Same box, same radius law, same target volume fraction, same budget of
{MAX_FAILURES:,} consecutive failed insertions; the median of {args.repeats} seeds, the two codes interleaved
seed by seed (porosim, packlab, porosim, ...) so that both see the same load.
Wall and CPU time are of the packing call alone (porosim: `Packer.pack`, including drawing the random
numbers and building the `Packing`; its numba kernels were compiled or loaded from the
cache beforehand, {warm:.2f} s). "overlaps" counts interpenetrating pairs over all runs
(cKDTree check, 1e-12 of a diameter slack). packlab draws its laws on 64 bins of radius;
porosim draws the continuous law. Both keep a sphere's radius until it is placed, except
in the log-normal case, where both draw a new radius after each failure
(`redraw_radius=True`; packlab `enforce_radii_distribution=False`).
Both are single-threaded, so CPU time (`time.process_time`) is the fairer measure on a
shared machine: wall time includes waiting for the cores other jobs hold. "outside the
kernel" is porosim's wall time spent outside its numba attempt loop (`info["kernel_time"]`):
drawing radii and centres, building and marking the exclusion bitmap or level map, the index
rebuilds, and building the `Packing` — the fixed costs. "attempts" counts every placement
tried, "attempts drawn" those porosim actually drew: in a box without redraw, once the level
map is built (only when its measured costs say it pays: "level map built" counts the runs
where it was; the others ran the plain loop with the bitmap, bit for bit), the attempts
certain to fail are counted by a geometric random number instead (the same law of outcomes;
`info["skipped_attempts"]`). "CPU per attempt" is the CPU time over all attempts. The
issue's target: 10x packlab's rate in wall time on the first case.

{table}
"""
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
