"""porosim-dense: dense random packings of non-equal spheres, up to jamming.

Registered as the packer ``dense`` through the ``porosim.packers`` entry point::

    p = porosim.packer("dense", volume_fraction=0.60).pack(box, radii, seed=1)
    p = porosim.packer("dense").pack(cell, radii, seed=1)      # as dense as it jams
"""

from .packer import DensePacker

__version__ = "0.1.0"
__all__ = ["DensePacker"]
