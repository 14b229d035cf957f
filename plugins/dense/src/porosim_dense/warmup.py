"""The ``porosim.warmup`` hook of dense: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """Jam a few dozen spheres, walled and periodic."""
    law = porosim.distribution("uniform", low=10e-6, high=20e-6)
    for periodic in (False, True):
        box = porosim.domain("box", lengths=(120e-6,) * 3, periodic=periodic)
        porosim.packer("dense", volume_fraction=0.3, allow_partial=True).pack(box, law, seed=0)
