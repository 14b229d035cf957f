"""Warm-up hook (entry point ``porosim.warmup``, run by ``porosim warm`` at install):
compiles this plugin's numba kernels, cached on disk, on a tiny problem, so that a user's
first run does not wait for the compiler."""

import warnings

import porosim

UM = 1e-6


def warmup() -> None:
    """Method 1 and Method 2 on a small box."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = porosim.distribution("uniform", low=8 * UM, high=12 * UM)
        box = porosim.domain("box", lengths=(100 * UM,) * 3)
        porosim.packer("3drsp-method1", face_goal=0.3, body_goal=0.2, contact=0.1).pack(box, law, seed=0)
        for parent, bricks in ((1.0, (1, 1, 1)), (0.5, (2, 2, 1))):
            porosim.packer("3drsp-method2", face_goal=0.3, body_goal=0.2, contact=0.1,
                           parent=parent, bricks=bricks).pack(box, law, seed=0)
