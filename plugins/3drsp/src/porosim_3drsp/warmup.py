"""The ``porosim.warmup`` hook of 3drsp: its numba kernels compiled into the disk cache
on a tiny problem (``porosim warm``, which silences the hook's warnings)."""

import porosim


def warmup() -> None:
    """Method 1 and Method 2 on a small box."""
    law = porosim.distribution("uniform", low=8e-6, high=12e-6)
    box = porosim.domain("box", lengths=(100e-6,) * 3)
    porosim.packer("3drsp-method1", face_goal=0.3, body_goal=0.2, contact=0.1).pack(box, law, seed=0)
    for parent, bricks in ((1.0, (1, 1, 1)), (0.5, (2, 2, 1))):
        porosim.packer("3drsp-method2", face_goal=0.3, body_goal=0.2, contact=0.1,
                       parent=parent, bricks=bricks).pack(box, law, seed=0)
