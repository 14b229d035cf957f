"""Warm-up hook (entry point ``porosim.warmup``, run by ``porosim warm`` at install):
compiles this plugin's numba kernels, cached on disk, on a tiny problem, so that a user's
first run does not wait for the compiler."""

import warnings

import porosim

UM = 1e-6


def warmup() -> None:
    """Filter and compact a small box."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = porosim.distribution("uniform", low=10 * UM, high=20 * UM)
        box = porosim.domain("box", lengths=(200 * UM,) * 3)
        dens = porosim.density("normal", axis="x", mean=100 * UM, std=40 * UM)
        porosim.packer("grid-compact", volume_fraction=0.05, density=dens).pack(box, law, seed=0)
