"""The ``porosim.warmup`` hook of thermal: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """A short laser scan over a small lattice bed with every effect, by each integrator."""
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
