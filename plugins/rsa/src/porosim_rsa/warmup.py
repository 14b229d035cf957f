"""Warm-up hook (entry point ``porosim.warmup``, run by ``porosim warm`` at install):
compiles this plugin's numba kernels, cached on disk, on a tiny problem, so that a user's
first run does not wait for the compiler."""

import warnings

import porosim

UM = 1e-6


def warmup() -> None:
    """Pack tiny boxes, walled and periodic, as rsa does any box."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = porosim.distribution("uniform", low=10 * UM, high=20 * UM)
        for periodic in (False, True):
            box = porosim.domain("box", lengths=(150 * UM,) * 3, periodic=periodic)
            porosim.packer("rsa", volume_fraction=0.1).pack(box, law, seed=0)
