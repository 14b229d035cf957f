"""Warm-up hook (entry point ``porosim.warmup``, run by ``porosim warm`` at install):
compiles this plugin's numba kernels, cached on disk, on a tiny problem, so that a user's
first run does not wait for the compiler."""

import warnings

import porosim

UM = 1e-6


def warmup() -> None:
    """Flow through one sphere: force drive in a periodic cube (in-place streaming, the
    pore list and the dense kernel) and pressure drive in a walled box, each at 8 cells
    across, both boundaries."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for periodic in (True, False):
            cell = porosim.domain("box", lengths=(100 * UM,) * 3, periodic=periodic)
            one = porosim.Packing(positions=[[50 * UM] * 3], radii=[30 * UM], domain=cell)
            for boundary in ("cli", "halfway"):
                for kernel in (("pores", "dense") if periodic else ("dense",)):
                    porosim.solver("lbm", resolution=8, max_steps=200, boundary=boundary,
                                   kernel=kernel).run(one)
