"""How right the analysis is: exact metrics against PoreSpy, marching cubes and theory.

Writes ``docs/benchmarks/analysis_validation.md`` and ``analysis_validation_g.png``:

1. porosity profile: porosim's exact profile against PoreSpy's
   ``metrics.porosity_profile`` on porosim's binary image (and on the partial-volume
   image) at several resolutions, for an rsa bed;
2. specific surface: the exact ``sum 4 pi r^2 / V`` against the marching-cubes area of
   the partial-volume image (scikit-image) at several resolutions;
3. g(r) of monodisperse rsa in a periodic cell at solid fractions 0.1, 0.2, 0.3 against
   the first-order RSA expansion ``1 + (2/3) rho V_lens(r)`` and the Percus–Yevick fluid.

Usage::

    .venv/bin/python benchmarks/analysis_validation.py [--out docs/benchmarks/analysis_validation.md]
"""

from __future__ import annotations

import argparse
import datetime
import math
from pathlib import Path

import numpy as np

import porosim
from porosim import analysis
from porosim.theory import percus_yevick_g


def bin_average(fn, r, w):
    sub = r[:, None] + ((np.arange(16) + 0.5) / 16 - 0.5)[None, :] * w
    return (fn(sub) * sub**2).sum(1) / (sub**2).sum(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--out", default=str(root / "docs" / "benchmarks" / "analysis_validation.md"))
    args = ap.parse_args()
    out = Path(args.out)
    import porespy as ps
    from skimage import measure

    box = porosim.domain("box", lengths=(1e-3,) * 3)
    law = porosim.distribution("uniform", low=30e-6, high=60e-6)
    bed = porosim.packer("rsa", volume_fraction=0.2).pack(box, law, seed=1)
    lines = ["# Analysis validation", "",
             f"Produced by `benchmarks/analysis_validation.py` on {datetime.date.today().isoformat()}.", "",
             f"## Porosity profile along z: exact against PoreSpy", "",
             f"rsa bed: {len(bed)} spheres, radii uniform in [30, 60] µm, 1 mm box with walls, "
             f"solid fraction {bed.volume_fraction:.4f}. One slab per voxel layer. PoreSpy's "
             "profile of porosim's image equals `porosity_profile(image)` to round-off (tested).", "",
             "| resolution | image, profile by | max abs difference from exact | mean difference |",
             "| ---: | --- | ---: | ---: |"]
    for res in (32, 64, 128, 256):
        exact = analysis.porosity_profile(bed, axis="z", bins=res).values
        im = bed.to_image(resolution=res)
        d = exact - ps.metrics.porosity_profile(analysis.porespy_image(im), axis=0).porosity
        lines.append(f"| {res} | binary, PoreSpy | {np.abs(d).max():.4f} | {d.mean():+.5f} |")
        im = bed.to_image(resolution=res, partial_volume=True)
        d = exact - analysis.porosity_profile(im, axis="z").values  # PoreSpy takes binary images
        lines.append(f"| {res} | partial volume, layer means | {np.abs(d).max():.4f} | {d.mean():+.5f} |")
    s_exact = float(analysis.specific_surface(bed))
    lines += ["", "## Specific surface: exact against marching cubes", "",
              f"Exact (no overlaps): sum 4 pi r^2 / V = {s_exact:.2f} m-1. Marching cubes "
              "(`skimage.measure.marching_cubes` at level 0.5 of the partial-volume image, padded "
              "so spheres at the walls are closed, then `mesh_surface_area`):", "",
              "| resolution | marching cubes (m-1) | relative difference |", "| ---: | ---: | ---: |"]
    for res in (64, 128, 256):
        im = bed.to_image(resolution=res, partial_volume=True)
        v, f, _, _ = measure.marching_cubes(np.pad(im.values, 1), level=0.5,
                                            spacing=(im.attrs["voxel_size"],) * 3)
        s_mc = measure.mesh_surface_area(v, f) / box.volume
        lines.append(f"| {res} | {s_mc:.2f} | {s_mc / s_exact - 1:+.4f} |")

    a = 25e-6
    d = 2 * a
    lines += ["", "## g(r) of random sequential addition", "",
              "Monodisperse spheres (d = 50 µm) by `rsa` in a periodic cube, minus-sampling "
              "estimator, bins of d/10, each value the bin average. `first order` is RSA's "
              "low-density expansion 1 + (2/3) rho V_lens(r) (derived on the "
              "[analysis page](../analysis.md#gr-and-its-check)); PY the Percus–Yevick fluid at the same "
              "solid fraction. sigma is the Poisson error of the bin's pair count.", ""]
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for phi, L in ((0.1, 2.0e-3), (0.2, 1.6e-3), (0.3, 1.4e-3)):
        cell = porosim.domain("box", lengths=(L,) * 3, periodic=(True, True, True))
        p = porosim.packer("rsa", volume_fraction=phi).pack(cell, porosim.FixedRadius(a), seed=2)
        g = analysis.radial_distribution(p, r_max=3 * d, bins=30)
        r = g["r"].values / d
        w = r[1] - r[0]
        rho = g.attrs["number_density"] * d**3
        first = bin_average(lambda x: np.where(
            x < 1, 0.0, 1 + 2 / 3 * rho * np.where(x < 2, math.pi / 12 * (4 + x) * np.clip(2 - x, 0, None) ** 2, 0.0)), r, w)
        py = bin_average(lambda x: percus_yevick_g(x * d, d, p.volume_fraction), r, w)
        count = g.attrs["n_reference"] * rho * 4 / 3 * math.pi * ((r + w / 2) ** 3 - (r - w / 2) ** 3)
        sigma = np.sqrt(2 * np.maximum(first, 1e-9) / count)
        lines += [f"Solid fraction {p.volume_fraction:.4f}, {len(p)} spheres:", "",
                  "| r/d | g (rsa) | first order | PY | sigma |", "| ---: | ---: | ---: | ---: | ---: |"]
        for k in np.flatnonzero((r > 1) & (r < 2.6)):
            lines.append(f"| {r[k]:.2f} | {g.values[k]:.3f} | {first[k]:.3f} | {py[k]:.3f} | {sigma[k]:.3f} |")
        lines.append("")
        line, = ax.plot(r, g.values, "o", ms=3, label=f"rsa, φ = {phi}")
        ax.plot(r, py, "-", color=line.get_color(), lw=1, label=f"Percus–Yevick, φ = {phi}")
    ax.set_xlabel("r / d")
    ax.set_ylabel("g(r)")
    ax.set_xlim(0.9, 3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out.with_name("analysis_validation_g.png"), dpi=110)
    lines += ["![g(r) of rsa against Percus-Yevick](analysis_validation_g.png)", ""]
    out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
