"""The ``porosim.warmup`` hook of grid-compact: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """Filter and compact a small box."""
    law = porosim.distribution("uniform", low=10e-6, high=20e-6)
    box = porosim.domain("box", lengths=(200e-6,) * 3)
    dens = porosim.density("normal", axis="x", mean=100e-6, std=40e-6)
    porosim.packer("grid-compact", volume_fraction=0.05, density=dens).pack(box, law, seed=0)
