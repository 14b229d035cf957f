"""The ``porosim.warmup`` hook of rsa: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import math

import numpy as np

import porosim

from ._driver import run_rsa


def warmup() -> None:
    """Pack tiny boxes, walled and periodic, as rsa does any box, one of them until the
    exclusion bitmap is in use; then fill a walled one with the level map and the skipping
    loop forced on (``skip=True``), which a box that small never builds by itself."""
    law = porosim.distribution("uniform", low=10e-6, high=20e-6)
    for periodic in (False, True):
        box = porosim.domain("box", lengths=(150e-6,) * 3, periodic=periodic)
        porosim.packer("rsa", volume_fraction=0.1).pack(box, law, seed=0)
    box = porosim.domain("box", lengths=(150e-6,) * 3)
    porosim.packer("rsa", max_failures=100_000).pack(box, law, seed=0)
    rng = np.random.default_rng(0)
    res = run_rsa(np.zeros(3), np.full(3, 150e-6), (False,) * 3,
                  lambda n: rng.uniform(10e-6, 20e-6, n), rng, target_volume=math.inf,
                  max_failures=100_000, r_floor=10e-6, r_bound=20e-6, skip=True)
    assert res.levels_at > 0, "the warm-up did not reach the skipping loop"
