"""The ``porosim.warmup`` hook of lbm: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """Flow through one sphere: force drive in a periodic cube (in-place streaming, the
    pore list and the dense kernel) and pressure drive in a walled box, each at 8 cells
    across, both boundaries; and a warm-started force drive at 16 cells (the wall distance
    and the read-ahead kernels of both layouts)."""
    for periodic in (True, False):
        cell = porosim.domain("box", lengths=(100e-6,) * 3, periodic=periodic)
        one = porosim.Packing(positions=[[50e-6] * 3], radii=[30e-6], domain=cell)
        for boundary in ("cli", "halfway"):
            for kernel in (("pores", "dense") if periodic else ("dense",)):
                porosim.solver("lbm", resolution=8, max_steps=200, boundary=boundary,
                               kernel=kernel).run(one)
        if periodic:
            for kernel in ("pores", "dense"):
                porosim.solver("lbm", resolution=16, max_steps=200, kernel=kernel,
                               warm_start=True).run(one)
