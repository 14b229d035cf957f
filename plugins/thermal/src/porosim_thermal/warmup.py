"""Warm-up hook (entry point ``porosim.warmup``, run by ``porosim warm`` at install):
compiles this plugin's numba kernels, cached on disk, on a tiny problem, so that a user's
first run does not wait for the compiler."""

import warnings

import porosim

UM = 1e-6


def warmup() -> None:
    """A short laser scan over a small lattice bed with every effect, by each integrator."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from porosim_thermal import raster
        from porosim_thermal.beds import lattice_bed
        bed = lattice_bed(3, 3, 1, spacing=28e-6)
        path = raster((42e-6, 42e-6), 40e-6, 20e-6, 1.0)
        effects = ["laser", "conduction", "convection", "radiation", "melting", "bonding"]
        for integrator in ("backward-euler", "crank-nicolson", "explicit"):
            for model, seen in (("seed", "centre"), ("conserving", "visible")):
                porosim.solver("thermal", path=path, integrator=integrator, output_times=3,
                               laser_model=model, beam_selection=seen,
                               contact_tolerance=1e-6).run(bed, effects)
