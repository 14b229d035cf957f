"""3DRSP Example 3: a cube minus two hemispheres, and any other domain.

The ``hemisphere`` domain is a box minus two balls centred at the middles of its x faces.
``3drsp-method1`` fills it like a brick: corners, edges, the six planar faces, the two
curved faces (spheres tangent to them), then the volume. The same packer fills any
porosim Domain through its signed distance -- shown with a small cylinder defined here.

Run: python tutorials/3drsp_hemisphere.py      (a few seconds)
"""
import os

import numpy as np
import scipy.stats

import porosim
from porosim import units
from porosim.validate import as_points

quick = os.environ.get("POROSIM_QUICK") == "1"
weibull = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7 * units.um))
L = (12 if quick else 20) * weibull.mean

# 1. Example 3B's shape (smaller): a 1.3 x 1 x 1 brick minus hemispheres of 0.2 and 0.4 L.
dom = porosim.domain("hemisphere", lengths=(1.3 * L, L, L), radii=(0.2 * L, 0.4 * L))
print(dom, f"volume {dom.volume / units.mm**3:.4f} mm3 (exact)")
p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.4, contact=0.2).pack(dom, weibull, seed=0)
print(p)
for face in dom.faces:
    print(f"  {face:12s} {int(p.arrays['face_' + face].sum()):4d} spheres, "
          f"covered {p.info['face_coverage'].get(face, float('nan')):.2f}")
assert dom.contains(p.positions, p.radii).all()
assert len(p.overlaps(tolerance=p.info["overlap_tolerance"])[0]) == 0


# 2. A domain the packer has never heard of: a cylinder (say, a filter cartridge).
class Cylinder(porosim.Domain):
    """Cylinder of radius R along z over [0, H] (m)."""

    name = "tutorial-cylinder"

    def __init__(self, radius, height):
        self.radius, self.height = float(radius), float(height)

    params = property(lambda self: {"radius": self.radius, "height": self.height})
    volume = property(lambda self: np.pi * self.radius ** 2 * self.height)
    bounds = property(lambda self: (np.zeros(3), np.array([2 * self.radius] * 2 + [self.height])))
    faces = property(lambda self: ("side", "zmin", "zmax"))

    def signed_distance(self, points):
        q = as_points(points)
        d = np.stack([np.hypot(q[:, 0] - self.radius, q[:, 1] - self.radius) - self.radius,
                      np.maximum(-q[:, 2], q[:, 2] - self.height)], axis=1)
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)

    def face_distance(self, face, points):
        q = as_points(points)
        if face == "side":
            return np.abs(np.hypot(q[:, 0] - self.radius, q[:, 1] - self.radius) - self.radius)
        return np.abs(q[:, 2] - (0.0 if face == "zmin" else self.height))


cyl = Cylinder(0.4 * L, L)
c = porosim.packer("3drsp-method1", face_goal=0.8, body_goal=0.5, contact=0.1).pack(cyl, weibull, seed=0)
print(c)
print("  on the curved side:", int(c.arrays["face_side"].sum()), "spheres")
assert cyl.contains(c.positions, c.radii).all()
