"""grid-compact: what rho and n_neighbor cost and buy.

rho (the gap bound of Algorithm 2, a fraction of the mean radius) and n_neighbor (the
neighbourhood of the y and z planes) trade the density of the compact bed and its
fidelity against time.  For each pair: the compact fraction (the largest volume fraction
the filter can reach with a uniform density, before radius de-biasing), compaction moves
per sphere, the share of spheres the exact overlap check had to move back, CPU time, and
the layering of the bed along z (coefficient of variation of a histogram of centre heights
with bins of a tenth of the mean diameter, divided by the value for independent points:
1 = no layering).

The same sweep is then run through `porosim.study` (compact fraction as the output, its
relative difference from the finest rho of the same seed as the "error"), whose
accuracy-cost plot is grid-compact-rho-study.png.

Run: .venv/bin/python benchmarks/grid_compact_rho_study.py [--quick]
Writes the "rho" section of docs/benchmarks/grid-compact.md and grid-compact-rho.png.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import porosim  # noqa: E402
from porosim import units  # noqa: E402

from grid_compact_common import PAGE, machine, table, write_section  # noqa: E402

LOW, HIGH = 40 * units.um, 60 * units.um
RHOS = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
NEIGHBOURS = [0, 1, 2]


def layering(z, lo, hi, bin_width):
    """CV of a histogram of z in [lo, hi] over the CV expected for independent points."""
    edges = np.arange(lo, hi, bin_width)
    h, _ = np.histogram(z, bins=edges)
    expected = 1 / np.sqrt(h.mean())
    return float(h.std() / h.mean() / expected)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    side = (2.0 if args.quick else 3.0) * units.mm
    seeds = 1 if args.quick else 3
    box = porosim.domain("box", lengths=(side,) * 3)
    radii = porosim.distribution("uniform", low=LOW, high=HIGH)
    porosim.packer("grid-compact").pack(porosim.domain("box", lengths=(0.5 * units.mm,) * 3), radii)
    rows, data = [], {}
    for nn in NEIGHBOURS:
        for rho in RHOS:
            pk = porosim.packer("grid-compact", rho=rho, n_neighbor=nn, overfill=1.6)
            fr, cpu, moves, back, lay = [], [], [], [], []
            for seed in range(seeds):
                c = time.process_time()
                p = pk.pack(box, radii, seed=seed)
                cpu.append(time.process_time() - c)
                fr.append(p.info["compact_fraction"])
                moves.append(p.info["compaction_moves"] / p.info["generated_count"])
                back.append(p.info["moved_back_count"] / len(p))
                z = p.positions[:, 2]
                lay.append(layering(z, 0.25 * side, 0.75 * side, 0.2 * radii.mean))
            row = dict(fraction=np.mean(fr), fraction_sd=np.std(fr), cpu=np.median(cpu),
                       n=len(p), moves=np.mean(moves), back=np.mean(back), layering=np.mean(lay))
            data[nn, rho] = row
            rows.append([nn, rho, f"{row['n']:,}", f"{row['fraction']:.4f} ± {row['fraction_sd']:.4f}",
                         f"{row['moves']:.1f}", f"{row['back']:.1%}", f"{row['cpu']:.3f}",
                         f"{row['layering']:.2f}"])
            print(rows[-1], flush=True)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), dpi=110)
    for nn in NEIGHBOURS:
        xs = RHOS
        axes[0].plot(xs, [data[nn, r]["fraction"] for r in xs], "o-", label=f"n_neighbor={nn}")
        axes[1].plot(xs, [data[nn, r]["cpu"] for r in xs], "o-", label=f"n_neighbor={nn}")
        axes[2].plot(xs, [data[nn, r]["layering"] for r in xs], "o-", label=f"n_neighbor={nn}")
    for ax, label in zip(axes, ["compact fraction", "CPU time per pack (s)",
                                "layering along z (1 = none)"]):
        ax.set_xscale("log")
        ax.set_xlabel("rho (fraction of the mean radius)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    png = PAGE.parent / "grid-compact-rho.png"
    fig.savefig(png)
    plt.close(fig)
    text = ["## The cost of rho and n_neighbor (`benchmarks/grid_compact_rho_study.py`)", "",
            f"Run {machine()}. Box {side / units.mm:.0f} mm with walls, radii uniform on "
            f"[40, 60] um, compact bed only (no filter), overfill 1.6, mean of {seeds} seed(s) "
            "(CPU time: median).", "",
            table(["n_neighbor", "rho / r_avg", "spheres", "compact fraction", "moves per sphere",
                   "moved back", "CPU (s)", "layering along z"], rows), "",
            f"![compact fraction, time and layering against rho]({png.name})", "",
            "Reading: a smaller rho packs a little denser and costs more compaction moves (the "
            "distances shrink by 2/3 per move, so moves grow like log(1/rho)), but the time is "
            "dominated by the exact overlap check, so rho is cheap to lower. n_neighbor >= 1 "
            "puts every sphere on the highest of (2n+1)^2 spheres of the layer below: the bed "
            "is looser, and its layers are flat and in register across the box (layering "
            "factor far above 1), which a KS test of centre heights detects. n_neighbor = 0 "
            "(the default) leaves the work to the exact check: denser, far less layered, and "
            "slower by the share of spheres moved back.", ""]
    # ---- the same through porosim.study: the accuracy-cost curve
    case = porosim.study.PackerCase("grid-compact",
                                    domain={"name": "box", "lengths": [side] * 3},
                                    radii={"name": "uniform", "low": LOW, "high": HIGH},
                                    params={"overfill": 1.6},
                                    outputs=("volume_fraction", "moved_back_count"))
    ds = porosim.study.sweep(case, knobs={"rho": RHOS, "n_neighbor": NEIGHBOURS[:2]},
                             seeds=seeds, reference={"rho": min(RHOS)}, target="volume_fraction",
                             target_error=0.01)
    png2 = PAGE.parent / "grid-compact-rho-study.png"
    porosim.study.plot(ds, png2, title="grid-compact: compact fraction vs rho (porosim.study)")
    text += ["### Through `porosim.study`", "",
             "`porosim.study.sweep(PackerCase('grid-compact', ...), knobs={'rho': [...], "
             "'n_neighbor': [0, 1]}, reference={'rho': min(rhos)})`: the error is the relative "
             "difference of the compact fraction from that at the smallest rho (same seed and "
             "n_neighbor), "
             "against the wall time of the pack.", "",
             f"![accuracy-cost curve of rho]({png2.name})", "",
             "```", porosim.study.summary(ds), "```", ""]
    path = write_section("rho", "\n".join(text))
    print("wrote", path)


if __name__ == "__main__":
    main()
