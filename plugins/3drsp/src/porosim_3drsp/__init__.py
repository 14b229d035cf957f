"""porosim-3drsp: the 3DRSP random sphere packers of Black & Cheviakov (SoftwareX 2022).

Registered through the ``porosim.packers`` entry point as ``3drsp-method1`` (walled unit
brick, reflected copies; also any curved domain) and ``3drsp-method2`` (periodic unit
brick with face spheres centred on the faces, plain copies)::

    p = porosim.packer("3drsp-method2", face_goal=1.0, body_goal=0.9, contact=0.1,
                       parent=0.5, bricks=(2, 2, 1)).pack(box, weibull, seed=0)

Results: ``p.info["unit_brick_spheres"]`` (the first that many spheres are the unit
brick), ``p.info["contact_tolerance"]`` (so ``p.contacts()`` is the paper's contact list),
``p.arrays["face_xmin"]`` ... ``["face_zmax"]`` (and curved faces such as
``face_hemisphere0``): boolean lists of the spheres on each face (the paper's ListXmin
...), ``p.arrays["brick"]`` and ``p.arrays["stage"]``. See ``docs/plugins/3drsp.md``.
"""

from .packer import Method1Packer, Method2Packer, PartialPackingWarning, face_lists, radius_ks
from .tangency import plane_row, solve, sphere_row

__version__ = "0.1.0"
__all__ = ["Method1Packer", "Method2Packer", "PartialPackingWarning", "solve", "sphere_row", "plane_row",
           "face_lists", "radius_ks"]
