"""The ``porosim.warmup`` hook of rsa: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """Pack tiny boxes, walled and periodic, as rsa does any box; then fill a walled one
    until the exclusion map and the skipping loop are in use."""
    law = porosim.distribution("uniform", low=10e-6, high=20e-6)
    for periodic in (False, True):
        box = porosim.domain("box", lengths=(150e-6,) * 3, periodic=periodic)
        porosim.packer("rsa", volume_fraction=0.1).pack(box, law, seed=0)
    box = porosim.domain("box", lengths=(150e-6,) * 3)
    porosim.packer("rsa", max_failures=100_000).pack(box, law, seed=0)
