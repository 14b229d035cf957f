"""A minimal third-party packer: one sphere per cell of a simple cubic lattice."""

import numpy as np

import porosim
from porosim.validate import check_positive


class LatticePacker(porosim.Packer):
    """Spheres on a simple cubic lattice of spacing ``spacing`` (m), radii from the law."""

    name = "lattice"

    def __init__(self, *, spacing: float):
        self.spacing = check_positive("spacing", spacing)

    def _pack(self, domain, radii, rng, progress):
        lo, hi = domain.bounds
        axes = [np.arange(lo[a] + self.spacing / 2, hi[a], self.spacing) for a in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        r = np.minimum(radii.sample(len(centres), rng), self.spacing / 2)
        keep = domain.contains(centres, r)
        return porosim.Packing(centres[keep], r[keep], domain,
                               info={"contact_tolerance": 1e-12 * self.spacing})
