"""How long the analysis takes on a million spheres: none of it may be the slow step.

The bed is 100^3 = 10^6 non-overlapping spheres in a periodic cube: a simple cubic lattice
of spacing s, each centre moved by up to 0.1 s along each axis and given a radius uniform
in [0.2, 0.4] s (so no two spheres overlap; solid fraction about 0.13). A lattice, not a
packer, so that the table measures the analysis and not the packing. Each step is timed
once after a warm-up call on a small bed (numba compiles once, cached on disk), on one
core (the kernels are serial). Written to ``docs/benchmarks/analysis_speed.md``.

Usage::

    .venv/bin/python benchmarks/analysis_speed.py [--quick] [--out docs/benchmarks/analysis_speed.md]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

import porosim
from porosim import analysis


def lattice_bed(n_side: int, spacing: float = 1e-4, seed: int = 0) -> porosim.Packing:
    rng = np.random.default_rng(seed)
    x = (np.arange(n_side) + 0.5) * spacing
    pos = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)
    pos += rng.uniform(-0.1, 0.1, pos.shape) * spacing
    radii = rng.uniform(0.2, 0.4, len(pos)) * spacing
    cell = porosim.Box((n_side * spacing,) * 3, periodic=True)
    return porosim.Packing(pos, radii, cell, info={"contact_tolerance": 0.3 * spacing})


CPU = []


def timed(fn):
    """Result, wall time (s); the process CPU time goes to CPU (the machine is shared:
    CPU time is what the step costs, wall time what it took with the others running)."""
    start, cpu = time.perf_counter(), time.process_time()
    out = fn()
    CPU.append(time.process_time() - cpu)
    return out, time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10^5 spheres, 256^3 (a smoke run)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "analysis_speed.md"))
    args = ap.parse_args()
    n_side, res = (46, 256) if args.quick else (100, 512)
    small = lattice_bed(6)
    for f in (lambda: small.to_image(resolution=16), lambda: small.to_image(resolution=16, partial_volume=True),
              lambda: analysis.porosity_profile(small), lambda: analysis.radial_distribution(small, r_max=2e-4)):
        f()  # warm-up: numba compiles (or loads its cache)
    p, t_make = timed(lambda: lattice_bed(n_side))
    CPU.clear()
    n = len(p)
    s = 1e-4
    rows = []
    image, t = timed(lambda: p.to_image(resolution=res))
    rows.append((f"to_image, binary, {res}^3", t, f"solid fraction {float(image.mean()):.4f}"))
    del image
    frac, t = timed(lambda: p.to_image(resolution=res, partial_volume=True))
    rows.append((f"to_image, partial volume (4^2 chords per cut cell), {res}^3", t, f"solid fraction {float(frac.mean()):.4f}"))
    del frac
    prof, t = timed(lambda: analysis.porosity_profile(p, axis="z", bins=res))
    rows.append((f"porosity_profile, {res} slabs (exact)", t, f"mean porosity {float(prof.mean()):.4f} "
                 f"(1 - volume fraction {1 - p.volume_fraction:.4f})"))
    g, t = timed(lambda: analysis.radial_distribution(p, r_max=3 * s, bins=100))
    rows.append(("radial_distribution, r_max = 3 spacings (about 110 neighbours each), 100 bins", t,
                 f"first peak g = {float(g.max()):.2f} at r = {float(g['r'][int(np.argmax(g.values))]) / s:.2f} s"))
    ss, t = timed(lambda: analysis.specific_surface(p))
    rows.append(("specific_surface", t, f"{float(ss):.6g} m-1"))
    h, t = timed(lambda: analysis.coordination_histogram(p))
    rows.append(("coordination_histogram (gap <= 0.3 s)", t, f"mean {h.attrs['mean']:.3f}"))
    with tempfile.TemporaryDirectory() as tmp:
        _, t = timed(lambda: p.write(Path(tmp) / "bed.vtp"))
        size = (Path(tmp) / "bed.vtp").stat().st_size / 1e6
        rows.append(("write bed.vtp", t, f"{size:.0f} MB"))
        _, t = timed(lambda: porosim.Packing.read(Path(tmp) / "bed.vtp"))
        rows.append(("read bed.vtp", t, ""))
    lines = [
        "# Analysis speed on a million spheres",
        "",
        f"Measured by `benchmarks/analysis_speed.py{' --quick' if args.quick else ''}` on "
        f"{datetime.date.today().isoformat()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores (serial kernels: one core), Python {platform.python_version()}.",
        "",
        f"Bed: {n} non-overlapping spheres, jittered simple cubic lattice, periodic cube of "
        f"{n_side} spacings (s = 0.1 mm), radii uniform in [0.2, 0.4] s, solid fraction "
        f"{p.volume_fraction:.4f}; built in {t_make:.2f} s. Times after a warm-up (numba compiled).",
        "",
        f"Load average when it ran: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores.",
        "",
        "| step | wall time (s) | CPU time (s) | result |",
        "| --- | ---: | ---: | --- |",
        *[f"| {name} | {t:.2f} | {c:.2f} | {note} |" for (name, t, note), c in zip(rows, CPU)],
        "",
    ]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
