"""Studies: what accuracy costs, measured before you choose — in this process or on Dask.

``porosim.study.sweep`` runs one case for every combination of knob values and every seed,
and returns an ``xarray.Dataset`` (dims: the knobs, then ``seed``) with each output, its
``wall_time`` and its ``error`` against the reference you give (a value, a function of the
knobs, or the finest setting, named by its knob values); ``plot`` draws error against wall
time (log-log) with the knob values beside the points, and ``summary`` says which setting
reaches 1 % fastest. With ``path=`` results are saved after every case, and a sweep that
was interrupted resumes where it stopped.

Run: python tutorials/study_sweep.py [--dask]
     (a few seconds; writes study_sweep.{nc,png}, quadrature.{toml,nc,png} in the current folder;
      --dask runs the same sweep on a dask.distributed LocalCluster with two workers)
"""
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import porosim
import porosim.cli
from porosim import study, units

um = units.um
L = 400 * um
QUICK = os.environ.get("POROSIM_QUICK") == "1"  # POROSIM_QUICK=1: smaller sweeps
POINTS = [1_000, 8_000, 64_000] if QUICK else [1_000, 8_000, 64_000, 512_000]


# 1. A case is any callable f(seed=..., **knobs) -> dict of floats, defined at the top level
#    of a module or script (so that Dask workers can import it and a results file can tell it
#    apart from other cases). Here: the solid volume fraction of a small bed, estimated from
#    n sample points, either random (Monte Carlo) or on a regular grid.
def bed() -> porosim.Packing:
    axis = (np.arange(3) + 0.5) * L / 3
    centres = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    radii = np.random.default_rng(42).uniform(30 * um, 60 * um, len(centres))
    return porosim.Packing(centres, radii, porosim.domain("box", lengths=(L, L, L)))


def solid_fraction(n: int, method: str, seed: int) -> dict:
    p = bed()
    if method == "random":
        points = np.random.default_rng(seed).uniform(0, L, (n, 3))
    else:  # a grid of about n points, shifted by the seed
        m = max(1, round(n ** (1 / 3)))
        shift = np.random.default_rng(seed).random(3)
        axis = (np.arange(m)[:, None] + shift) * L / m
        points = np.stack(np.meshgrid(axis[:, 0], axis[:, 1], axis[:, 2], indexing="ij"), -1).reshape(-1, 3)
    distance, nearest = cKDTree(p.positions).query(points)
    return {"volume_fraction": float(np.mean(distance <= p.radii[nearest]))}


STUDY_FILE = """
title = "pi by quadrature: midpoint rule against stratified sampling"
[case]
function = "porosim.study:example_quadrature"
[knobs]
n = [10, 100, 1000, 10000]
rule = ["midpoint", "stratified"]
[sweep]
seeds = 2
reference = 3.141592653589793
[output]
path = "quadrature.nc"
figure = "quadrature.png"
"""


def main() -> None:
    exact = bed().volume_fraction  # no sphere crosses a wall: the exact solid fraction
    print(f"exact volume fraction {exact:.6f}")
    knobs = {"n": {"values": POINTS, "long_name": "sample points"},
             "method": ["random", "grid"]}

    # 2. The sweep: 4 x 2 settings (3 x 2 when quick), 3 seeds each; saved after every case.
    start = time.perf_counter()
    ds = study.sweep(solid_fraction, knobs, seeds=3, reference=exact, path="study_sweep.nc",
                     title="volume fraction from sample points")
    print(f"{ds.attrs['cases_finished']} cases in {time.perf_counter() - start:.2f} s")
    print(ds[["volume_fraction", "error", "wall_time"]].mean("seed").to_dataframe())
    print(study.summary(ds))                          # one line per curve (method)
    print("wrote", study.plot(ds, "study_sweep.png"))  # error against wall time, log-log

    # 3. Resume: the same call finds every case in study_sweep.nc and computes none of them
    #    (a grown grid, e.g. one more n, would compute only the new cases).
    start = time.perf_counter()
    again = study.sweep(solid_fraction, knobs, seeds=3, reference=exact, path="study_sweep.nc")
    print(f"resumed: {again.attrs['cases_reused']} cases read back, none recomputed "
          f"({time.perf_counter() - start:.2f} s), identical: "
          f"{bool((again['volume_fraction'] == ds['volume_fraction']).all())}")
    print("reopened:", porosim.open_result("study_sweep.nc")["error"].attrs["reference"])

    # 4. The reference can also be the finest run (self-convergence, seed by seed): you say
    #    which setting is the finest, here the most sample points.
    fine = study.sweep(solid_fraction, {"n": POINTS, "method": ["grid"]}, seeds=2,
                       reference={"n": max(POINTS)})
    print("against the finest run:", study.summary(fine))

    # ...and a packer or a solver is swept through its parameters (here rsa's target volume
    # fraction, if the plugin is installed: is the target reached, are the radii the law's?).
    if "rsa" in porosim.available("packers"):
        case = study.PackerCase("rsa", {"name": "box", "lengths": [L] * 3},
                                {"name": "uniform", "low": 20 * um, "high": 40 * um},
                                outputs=("volume_fraction", "ks_distance", "spheres"))
        rsa = study.sweep(case, {"volume_fraction": [0.05, 0.1, 0.2]}, seeds=2, target="volume_fraction",
                          reference=lambda volume_fraction: volume_fraction)
        # (the packed fraction is "volume_fraction_result": the knob has the name "volume_fraction")
        print(rsa[["volume_fraction_result", "ks_distance", "error"]].mean("seed").to_dataframe())

    # 5. A study file runs from the command line: `porosim sweep quadrature.toml` (here through
    #    porosim.cli.main); it resumes like the call above, and writes the netCDF and the PNG.
    Path("quadrature.toml").write_text(STUDY_FILE)
    porosim.cli.main(["sweep", "quadrature.toml", "--quiet"])

    # 6. The same sweep on Dask: client="local" starts a LocalCluster; a distributed.Client,
    #    a cluster object (dask-jobqueue) or an address "tcp://host:8786" work the same way.
    if "--dask" in sys.argv:
        start = time.perf_counter()
        there = study.sweep(solid_fraction, knobs, seeds=3, reference=exact, client="local", workers=2)
        print(f"on a LocalCluster: {time.perf_counter() - start:.1f} s, same result: "
              f"{bool((there['volume_fraction'] == ds['volume_fraction']).all())}")


if __name__ == "__main__":
    main()
