"""A domain of your own: an annular filter cartridge, filled by packers that know nothing of it.

A Domain needs its volume, bounds, signed distance (negative inside) and named faces; the
packers and the contact graph work through those alone. What else a packer may ask is
declared on porosim.Domain with a default (docs/plugins.md, "Domain capabilities"): here
the exact face areas, which 3drsp-method1 uses for its face goals (it estimates them
otherwise); the curved faces it fills through the signed distance.
Run: python tutorials/custom_domain.py
"""

import os

import numpy as np

import porosim
from porosim import units
from porosim.validate import as_points


class Annulus(porosim.Domain):
    """The ring between two coaxial cylinders along z: inner radius ``inner``, outer radius
    ``outer`` and height ``height`` (m), base at the origin."""

    name = "annulus"

    def __init__(self, inner: float, outer: float, height: float):
        if not 0 < inner < outer:
            raise porosim.ParameterError(f"inner={inner!r}, outer={outer!r}: need 0 < inner < outer")
        self.inner, self.outer, self.height = float(inner), float(outer), float(height)

    @property
    def params(self):
        return {"inner": self.inner, "outer": self.outer, "height": self.height}

    @property
    def volume(self):
        return np.pi * (self.outer**2 - self.inner**2) * self.height

    @property
    def bounds(self):
        return np.array([-self.outer, -self.outer, 0.0]), np.array([self.outer, self.outer, self.height])

    @property
    def faces(self):
        return ("inner", "outer", "bottom", "top")

    def _parts(self, points):
        p = as_points(points)
        rho = np.hypot(p[:, 0], p[:, 1])
        return {"inner": self.inner - rho, "outer": rho - self.outer,
                "bottom": -p[:, 2], "top": p[:, 2] - self.height}

    def signed_distance(self, points):
        # exact inside (the nearest wall); outside it is a lower bound, enough for packers
        return np.max(np.stack(list(self._parts(points).values())), axis=0)

    def face_distance(self, face, points):
        self._check_face(face)
        return np.abs(self._parts(points)[face])

    def face_area(self, face):
        self._check_face(face)
        if face in ("inner", "outer"):
            return 2 * np.pi * getattr(self, face) * self.height
        return np.pi * (self.outer**2 - self.inner**2)


porosim.register("domains", "annulus", Annulus)  # now porosim.domain("annulus", ...) works too
quick = os.environ.get("POROSIM_QUICK") == "1"  # a smaller cartridge for the test suite
size = 0.6 if quick else 1.0
cartridge = porosim.domain("annulus", inner=0.3 * size * units.mm, outer=0.8 * size * units.mm,
                           height=0.6 * size * units.mm)
radii = porosim.distribution("uniform", low=25 * units.um, high=45 * units.um)

packers = [("rsa", {"volume_fraction": 0.2}), ("grid-compact", {"volume_fraction": 0.2}),
           ("3drsp-method1", {"face_goal": 0.6, "body_goal": 0.4})]
for name, params in packers:
    if name not in porosim.available("packers"):
        continue
    bed = porosim.packer(name, **params).pack(cartridge, radii, seed=2)
    overlap = bed.info.get("overlap_tolerance", 0.0)  # 3drsp allows round-off (1e-9 r) contacts
    assert cartridge.contains(bed.positions, bed.radii).all() and len(bed.overlaps(overlap)[0]) == 0
    near_core = cartridge.face_distance("inner", bed.positions) <= bed.radii + 1 * units.um
    print(f"{name:>13}: {len(bed)} spheres, volume fraction {bed.volume_fraction:.3f}, "
          f"{int(near_core.sum())} touch the inner wall")

bed.write("cartridge.nc")  # the domain is saved with it (its module and class, and its name)
print(porosim.Packing.read("cartridge.nc").domain)
