"""Domains: regions whose spheres must lie inside (lengths in metres).

:class:`Domain` is the abstract role every domain plugin implements; :class:`Box` is the
core's axis-aligned box with optional periodic axes. A domain is described by its
constructor keywords (``params``), which is also what it saves to files.

Besides the geometry every domain has, the ABC declares the *capabilities* a packer may
ask for, each with a default that is right for any domain: whether it fills its bounding
box (:attr:`~Domain.fills_bounds`), the balls cut out of it (:attr:`~Domain.cavities`)
and whether the box minus those balls is the whole domain
(:attr:`~Domain.bounds_minus_cavities`), which faces lie on the box's planes
(:attr:`~Domain.plane_faces`) and which are curved (:attr:`~Domain.curved_faces`, known
through :meth:`~Domain.signed_distance` and :meth:`~Domain.face_distance`), and the exact
area of a face where the domain knows it (:meth:`~Domain.face_area`).
"""

from __future__ import annotations

import abc
import importlib
from typing import Any, ClassVar, NamedTuple

import numpy as np

from .validate import as_points, check_flags, check_vector
from .errors import ParameterError

AXES = ("x", "y", "z")
BOX_FACES = tuple(f"{a}{side}" for a in AXES for side in ("min", "max"))


class Cavity(NamedTuple):
    """A ball cut out of a domain's bounding box, which is one of the domain's faces."""

    face: str
    """Name of the face the ball's surface makes (one of the domain's ``faces``)."""
    centre: np.ndarray
    """Centre of the ball, shape (3,) (m)."""
    radius: float
    """Radius of the ball (m), > 0."""


class Domain(abc.ABC):
    """A region in space that spheres must lie in.

    Subclasses set ``name`` (the registry name), implement :meth:`signed_distance`,
    :attr:`volume`, :attr:`bounds`, :attr:`faces` and :meth:`face_distance`, and
    return their constructor keywords from :attr:`params`. The capabilities below
    (:attr:`fills_bounds`, :attr:`cavities`, :attr:`bounds_minus_cavities`,
    :attr:`plane_faces`, :attr:`curved_faces`, :meth:`face_area`) have defaults that hold
    for any domain; a domain that knows more overrides them, and packers may use them.
    """

    name: ClassVar[str] = ""

    # --- what every domain provides -------------------------------------------------
    @property
    @abc.abstractmethod
    def params(self) -> dict[str, Any]:
        """Constructor keywords that rebuild this domain (JSON-compatible)."""

    @property
    @abc.abstractmethod
    def volume(self) -> float:
        """Volume of the region (m3)."""

    @property
    @abc.abstractmethod
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lo, hi)``, each of shape (3,) (m)."""

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        """Per axis, whether the domain wraps around (default: no axis)."""
        return (False, False, False)

    @property
    def lengths(self) -> np.ndarray:
        """Side lengths of the bounding box (m)."""
        lo, hi = self.bounds
        return hi - lo

    @property
    def fills_bounds(self) -> bool:
        """Whether the domain is its whole bounding box (default ``False``).

        A packer may then keep spheres inside with the box's planes alone (walls on the
        non-periodic axes) instead of calling :meth:`signed_distance`.
        """
        return False

    @property
    def cavities(self) -> tuple[Cavity, ...]:
        """Balls cut out of the bounding box, each a face of the domain (default: none).

        A packer may treat each as an obstacle whose surface it can touch exactly.
        """
        return ()

    @property
    def bounds_minus_cavities(self) -> bool:
        """Whether the domain is exactly its bounding box minus its :attr:`cavities`
        (default: :attr:`fills_bounds`).

        A packer may then keep spheres inside with the box's walls and the cavities alone,
        without calling :meth:`contains` or :meth:`signed_distance`.
        """
        return self.fills_bounds

    @property
    def plane_faces(self) -> tuple[str, ...]:
        """Faces that lie on planes of the bounding box, each named by its plane
        (``xmin`` ... ``zmax``); default: the faces so named."""
        return tuple(f for f in self.faces if f in BOX_FACES)

    @property
    def curved_faces(self) -> tuple[str, ...]:
        """Faces that are neither :attr:`plane_faces` nor :attr:`cavities`: known only
        through :meth:`signed_distance` and :meth:`face_distance` (default: the rest)."""
        known = set(self.plane_faces) | {c.face for c in self.cavities}
        return tuple(f for f in self.faces if f not in known)

    def face_area(self, face: str) -> float | None:
        """Exact area (m2) of ``face``, or ``None`` when the domain does not know it in
        closed form (the default; a packer then estimates it)."""
        self._check_face(face)
        return None

    @abc.abstractmethod
    def signed_distance(self, points: Any) -> np.ndarray:
        """Signed distance of ``points`` (N, 3) to the boundary (m), negative inside.

        Periodic axes are not boundaries and do not contribute.
        """

    @property
    @abc.abstractmethod
    def faces(self) -> tuple[str, ...]:
        """Names of the boundary parts, e.g. ``("xmin", ..., "zmax")``."""

    @abc.abstractmethod
    def face_distance(self, face: str, points: Any) -> np.ndarray:
        """Unsigned distance (m) of ``points`` (N, 3) to the face named ``face``."""

    def contains(self, centres: Any, radii: Any) -> np.ndarray:
        """Whether each sphere lies fully inside the domain, shape (N,).

        On periodic axes only the centre must lie in ``[lo, hi)``.
        """
        centres = as_points(centres, "centres")
        radii = np.broadcast_to(np.asarray(radii, dtype=float), (len(centres),))
        inside = self.signed_distance(centres) <= -radii
        lo, hi = self.bounds
        for axis, wraps in enumerate(self.periodic):
            if wraps:
                inside &= (centres[:, axis] >= lo[axis]) & (centres[:, axis] < hi[axis])
        return inside

    def wrap(self, points: Any) -> np.ndarray:
        """Points mapped into ``[lo, hi)`` along the periodic axes."""
        points = as_points(points).copy()
        lo, hi = self.bounds
        for axis, wraps in enumerate(self.periodic):
            if wraps:
                points[:, axis] = lo[axis] + np.mod(points[:, axis] - lo[axis], hi[axis] - lo[axis])
        return points

    def _check_face(self, face: str) -> None:
        if face not in self.faces:
            raise ParameterError(f"face={face!r} is invalid: must be one of {', '.join(self.faces)}")

    # --- serialisation ----------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """JSON-compatible description; :meth:`from_dict` rebuilds the domain."""
        from ._version import __version__
        return {"@module": type(self).__module__, "@class": type(self).__name__,
                "@version": __version__, "name": self.name, "params": self.params}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "Domain":
        """Rebuild a domain saved by :meth:`as_dict`: the class named by its ``@module``
        and ``@class`` keys, called with its ``params``.

        Descriptions without those keys (files of porosim before 0.1) hold only the
        registry ``name``; :func:`porosim.io.domain_from_dict` reads those too.
        """
        try:
            module, cls_name, params = d["@module"], d["@class"], dict(d["params"])
        except (KeyError, TypeError):
            raise ParameterError(f"d={d!r} is invalid: must be a domain description with "
                                 "'@module', '@class' and 'params' keys") from None
        try:
            cls = getattr(importlib.import_module(module), cls_name)
        except (ImportError, AttributeError) as exc:
            raise ParameterError(f"d={d!r} is invalid: its class {module}.{cls_name} cannot be "
                                 f"imported ({type(exc).__name__}: {exc})") from exc
        if not (isinstance(cls, type) and issubclass(cls, Domain)):
            raise ParameterError(f"d={d!r} is invalid: {module}.{cls_name} is not a porosim Domain")
        return cls(**params)

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and _same(self.params, other.params)

    def __hash__(self) -> int:
        return hash((type(self).__name__, repr(self.params)))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple, np.ndarray)) or isinstance(b, (list, tuple, np.ndarray)):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


class Box(Domain):
    """Axis-aligned box ``[origin, origin + lengths]`` (m), walls or periodic per axis.

    Faces are ``xmin, xmax, ymin, ymax, zmin, zmax``. A periodic axis has no walls: its
    faces still name the planes (used e.g. to list the spheres cut by them).
    """

    name = "box"

    def __init__(self, lengths: Any, origin: Any = (0.0, 0.0, 0.0),
                 periodic: Any = (False, False, False)) -> None:
        self._lengths = check_vector("lengths", lengths, positive=True)
        self._origin = check_vector("origin", origin)
        self._periodic = check_flags("periodic", periodic)
        self._lengths.flags.writeable = False
        self._origin.flags.writeable = False

    @property
    def params(self) -> dict[str, Any]:
        return {"lengths": self._lengths.tolist(), "origin": self._origin.tolist(),
                "periodic": list(self._periodic)}

    @property
    def origin(self) -> np.ndarray:
        return self._origin

    @property
    def lengths(self) -> np.ndarray:
        return self._lengths

    @property
    def volume(self) -> float:
        return float(np.prod(self._lengths))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._origin.copy(), self._origin + self._lengths

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return self._periodic  # type: ignore[return-value]

    @property
    def fills_bounds(self) -> bool:
        return True

    @property
    def faces(self) -> tuple[str, ...]:
        return BOX_FACES

    def face_area(self, face: str) -> float:
        """Area (m2) of the face: the product of the two other side lengths."""
        self._check_face(face)
        return float(np.prod(np.delete(self._lengths, AXES.index(face[0]))))

    def signed_distance(self, points: Any) -> np.ndarray:
        points = as_points(points)
        lo, hi = self.bounds
        walls = [a for a in range(3) if not self._periodic[a]]
        if not walls:
            return np.full(len(points), -np.inf)
        # per-axis signed distance to the slab [lo, hi]
        d = np.maximum(lo[walls] - points[:, walls], points[:, walls] - hi[walls])
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(d.max(axis=1), 0.0)
        return outside + inside

    def face_distance(self, face: str, points: Any) -> np.ndarray:
        self._check_face(face)
        points = as_points(points)
        axis = AXES.index(face[0])
        plane = self.bounds[0 if face.endswith("min") else 1][axis]
        return np.abs(points[:, axis] - plane)
