"""Jamming fractions of polydisperse beds against Desmond & Weeks (2014).

Desmond & Weeks (2014, Phys. Rev. E 90, 022204, eq. 5): random close packing of
frictionless spheres at phi_RCP = 0.634 + 0.0658 delta + 0.0857 S delta^2, with delta the
polydispersity (std / mean of the radii) and S their skewness. porosim's ``dense`` with
``volume_fraction=None`` in a periodic cube sized for about N spheres, for uniform and
log-normal radius laws with delta 0.1 to 0.4. Writes ``docs/benchmarks/dense_dw.md``,
``.json`` and ``.png``.

Usage::

    .venv/bin/python benchmarks/dense_dw.py [--n 4000] [--deltas 0.1 0.2 0.3 0.4]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import scipy.stats

import porosim
from porosim import units

UM = units.um
OUT = Path(__file__).resolve().parents[1] / "docs" / "benchmarks"


def law(kind: str, delta: float):
    m = 10 * UM
    if kind == "uniform":
        w = math.sqrt(3.0) * delta * m
        return porosim.distribution("uniform", low=m - w, high=m + w)
    s = math.sqrt(math.log(1.0 + delta**2))
    return porosim.distribution(scipy.stats.lognorm(s, scale=m * math.exp(-0.5 * s * s)))


def moments(r: np.ndarray) -> tuple[float, float]:
    return float(r.std() / r.mean()), float(scipy.stats.skew(r))


def dw(delta: float, skew: float) -> float:
    return 0.634 + 0.0658 * delta + 0.0857 * skew * delta**2


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--deltas", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(OUT / "dense_dw.md"))
    args = ap.parse_args(argv)

    porosim.packer("dense").pack(porosim.domain("box", lengths=(150 * units.um,) * 3,
                                                periodic=(True,) * 3),
                                 porosim.FixedRadius(10 * units.um), seed=0)  # compile / load
    rows = []
    for kind in ("uniform", "lognormal"):
        for delta in args.deltas:
            lw = law(kind, delta)
            q = np.asarray(lw.ppf((np.arange(4096) + 0.5) / 4096))
            d_law, s_law = moments(q)
            pred = dw(d_law, s_law)
            side = (args.n * lw.mean_volume / pred) ** (1 / 3)
            cell = porosim.domain("box", lengths=(side,) * 3, periodic=(True,) * 3)
            t, c = time.perf_counter(), time.process_time()
            p = porosim.packer("dense").pack(cell, lw, seed=args.seed)
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            c = time.process_time()
            f = porosim.packer("dense", resolve_jamming=False).pack(cell, lw, seed=args.seed)
            cpu_fast = time.process_time() - c
            d_bed, s_bed = moments(p.radii)
            row = {"law": kind, "delta": delta, "delta_law": d_law, "skewness_law": s_law,
                   "delta_bed": d_bed, "skewness_bed": s_bed, "n": len(p),
                   "phi": p.volume_fraction, "jamming_fraction": p.info["jamming_fraction"],
                   "desmond_weeks": pred, "desmond_weeks_bed": dw(d_bed, s_bed),
                   "coordination": p.info["coordination"], "rattlers": p.info["rattlers"],
                   "wall": wall, "cpu": cpu, "phi_fast": f.volume_fraction,
                   "jamming_fraction_fast_min": f.info["jamming_fraction"],
                   "removed_fast": f.info["removed"], "cpu_fast": cpu_fast}
            rows.append(row)
            print(json.dumps(row), flush=True)

    lines = ["| law | delta | skewness | spheres | volume fraction | jamming fraction "
             "| Desmond & Weeks | difference (jamming − DW) | coordination | rattlers "
             "| CPU (s) | unresolved: volume fraction | removed | CPU (s) |",
             "|" + "---|" * 14]
    for r in rows:
        lines.append(f"| {r['law']} | {r['delta_law']:.3f} | {r['skewness_law']:.3f} | "
                     f"{r['n']} | {r['phi']:.4f} | {r['jamming_fraction']:.4f} | "
                     f"{r['desmond_weeks']:.4f} | {r['jamming_fraction'] - r['desmond_weeks']:+.4f} "
                     f"| {r['coordination']:.2f} | {r['rattlers']} | {r['cpu']:.2f} | "
                     f"{r['phi_fast']:.4f} | {r['removed_fast']} | {r['cpu_fast']:.2f} |")
    table = "\n".join(lines)
    print(table)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    dd = np.linspace(0.0, max(args.deltas) * 1.05, 100)
    for kind, colour in (("uniform", "C0"), ("lognormal", "C1")):
        sel = [r for r in rows if r["law"] == kind]
        if kind == "uniform":
            curve = dw(dd, 0.0)
        else:
            curve = dw(dd, 3 * dd + dd**3)   # skewness of a log-normal law of polydispersity dd
        ax.plot(dd, curve, "-", color=colour, label=f"Desmond & Weeks, {kind}")
        ax.plot([r["delta_law"] for r in sel], [r["jamming_fraction"] for r in sel], "o",
                color=colour, label=f"porosim dense, {kind} (jamming)")
        ax.plot([r["delta_law"] for r in sel], [r["phi"] for r in sel], "x", color=colour,
                label=f"porosim dense, {kind} (returned)")
    ax.set_xlabel("polydispersity δ (std / mean of the radii)")
    ax.set_ylabel("volume fraction")
    ax.set_title(f"Random close packing, periodic, about {args.n} spheres")
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out.with_suffix(".png"), dpi=120)

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = f"""# Dense packings: jamming fractions against Desmond & Weeks (2014)

Generated by `benchmarks/dense_dw.py --n {args.n}` on {stamp} ({platform.machine()},
{os.cpu_count()} logical cores shared with other jobs, Python {platform.python_version()}).
Do not edit by hand: re-run the script.

`volume_fraction=None` in a periodic cube sized for about {args.n} spheres, seed
{args.seed}. delta and skewness are those of the law (from 4096 quantiles). "jamming
fraction" is `info["jamming_fraction"]` (the largest overlap-free scale of the jammed
bed), "volume fraction" the bed returned at the drawn radii. Desmond & Weeks (2014, Phys.
Rev. E 90, 022204, eq. 5): phi = 0.634 + 0.0658 delta + 0.0857 S delta^2; their fit is
good to about ±0.003 over the laws they simulated. The jamming fraction depends on the
protocol: `dense` quenches random centres deep (at `quench_fraction` = 0.75) before it
decompresses to jamming, which jams denser than Desmond & Weeks' protocol, most for
monodisperse and little-skewed laws (the packer draws its radii for that: see
`quench_jamming_estimate` in the plugin's `_fit.py`); a shallower quench jams lower.
"unresolved": the same case with `resolve_jamming=False` (radii drawn 0.0005 looser, the
decompression stopped once they fit; "removed": spheres taken out at random because the
bed jammed below the drawn radii, 0 when the draw was sound).

{table}

![jamming fraction against polydispersity](dense_dw.png)
"""
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"generated": stamp, "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
