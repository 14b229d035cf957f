"""porosim-hemisphere: the domain of 3DRSP's Example 3 (Black & Cheviakov 2022, Section 4).

A box ``[origin, origin + lengths]`` minus two balls centred at the middles of its two x
faces, of radii ``radii = (R0, R1)``, each at most half the box's smallest side (so each
ball cuts exactly a hemisphere out of the box and the two never meet). Lengths in metres.

Registered as the domain ``hemisphere`` through the ``porosim.domains`` entry point::

    dom = porosim.domain("hemisphere", lengths=(L, L, L), radii=(0.5 * L, 0.5 * L))

Faces: ``xmin, xmax, ymin, ymax, zmin, zmax`` (the box planes; the x faces have a disc of
radius R removed) and the curved ``hemisphere0`` (at xmin) and ``hemisphere1`` (at xmax).

>>> dom = Hemisphere(lengths=(2.0, 2.0, 2.0), radii=(0.5, 0.5))
>>> round(dom.volume, 12) == round(8 - 2 * 3.141592653589793 / 3 * 0.25, 12)
True
>>> dom.signed_distance([[1.0, 1.0, 1.0], [0.0, 1.0, 1.0]]).tolist()
[-0.5, 0.5]
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from porosim import Cavity, Domain
from porosim.validate import check_vector
from porosim.validate import as_points
from porosim.errors import ParameterError

__version__ = "0.1.0"
__all__ = ["Hemisphere"]


class Hemisphere(Domain):
    """Box minus two hemispheres centred on the middles of its x faces (m).

    Parameters
    ----------
    lengths : three floats > 0
        Box side lengths (m).
    radii : two floats >= 0
        Radii (m) of the balls centred on the xmin and xmax faces, each at most half of
        the smallest side; 0 removes nothing.
    origin : three floats
        Low corner of the box (m).

    Notes
    -----
    :meth:`signed_distance` is ``max(box, R0 - |x - c0|, R1 - |x - c1|)``. Inside the
    domain it is the exact distance to the boundary (a nearest point on one part's surface
    that lies outside another part is never the nearest: the segment to it crosses that
    other part's surface first); outside it has the right sign and is a lower bound.
    """

    name = "hemisphere"

    def __init__(self, lengths: Any, radii: Any = (0.0, 0.0),
                 origin: Any = (0.0, 0.0, 0.0)) -> None:
        self._lengths = check_vector("lengths", lengths, positive=True)
        self._origin = check_vector("origin", origin)
        self._radii = check_vector("radii", radii, length=2, positive=True, allow_zero=True)
        limit = 0.5 * float(self._lengths.min())
        if np.any(self._radii > limit):
            raise ParameterError(f"radii={self._radii.tolist()!r} is invalid: each must be "
                                 f"<= half the smallest side ({limit!r} m)")
        for arr in (self._lengths, self._origin, self._radii):
            arr.flags.writeable = False

    # --- description ------------------------------------------------------------------
    @property
    def params(self) -> dict[str, Any]:
        return {"lengths": self._lengths.tolist(), "radii": self._radii.tolist(),
                "origin": self._origin.tolist()}

    @property
    def origin(self) -> np.ndarray:
        return self._origin

    @property
    def lengths(self) -> np.ndarray:
        return self._lengths

    @property
    def radii(self) -> np.ndarray:
        """Radii (R0, R1) of the two hemispheres (m)."""
        return self._radii

    @property
    def centres(self) -> np.ndarray:
        """Centres (2, 3) of the two balls: middles of the xmin and xmax faces (m)."""
        mid = self._origin + 0.5 * self._lengths
        c = np.array([mid, mid])
        c[0, 0] = self._origin[0]
        c[1, 0] = self._origin[0] + self._lengths[0]
        return c

    @property
    def cavities(self) -> tuple[Cavity, ...]:
        """The two balls (those of radius > 0), faces ``hemisphere0`` and ``hemisphere1``."""
        return tuple(Cavity(f"hemisphere{k}", c, float(r))
                     for k, (c, r) in enumerate(zip(self.centres, self._radii)) if r > 0)

    @property
    def bounds_minus_cavities(self) -> bool:
        """True: the domain is its box minus its cavities."""
        return True

    @property
    def volume(self) -> float:
        """Box volume minus two half balls (exact)."""
        return float(np.prod(self._lengths) - 2.0 / 3.0 * math.pi * np.sum(self._radii ** 3))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._origin.copy(), self._origin + self._lengths

    @property
    def faces(self) -> tuple[str, ...]:
        return ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax", "hemisphere0", "hemisphere1")

    def face_area(self, face: str) -> float:
        """Area (m2) of a face: the x faces lose a disc, a hemisphere is 2 pi R^2."""
        self._check_face(face)
        lx, ly, lz = self._lengths
        if face.startswith("hemisphere"):
            return float(2.0 * math.pi * self._radii[int(face[-1])] ** 2)
        area = {"x": ly * lz, "y": lx * lz, "z": lx * ly}[face[0]]
        if face[0] == "x":
            area -= math.pi * self._radii[0 if face == "xmin" else 1] ** 2
        return float(area)

    # --- geometry ---------------------------------------------------------------------
    def signed_distance(self, points: Any) -> np.ndarray:
        p = as_points(points)
        lo, hi = self.bounds
        d = np.maximum(lo - p, p - hi)
        box = np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)
        out = box
        for c, r in zip(self.centres, self._radii):
            if r > 0:
                out = np.maximum(out, r - np.linalg.norm(p - c, axis=1))
        return out

    def face_distance(self, face: str, points: Any) -> np.ndarray:
        """Unsigned distance to a face's plane, or to a hemisphere's spherical surface."""
        self._check_face(face)
        p = as_points(points)
        if face.startswith("hemisphere"):
            k = int(face[-1])
            return np.abs(np.linalg.norm(p - self.centres[k], axis=1) - self._radii[k])
        axis = "xyz".index(face[0])
        lo, hi = self.bounds
        plane = lo[axis] if face.endswith("min") else hi[axis]
        return np.abs(p[:, axis] - plane)
