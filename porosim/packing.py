"""The :class:`Packing`: spheres (centres and radii in metres) inside a :class:`Domain`.

It is the object every packer returns and every solver reads, in the manner of
``ase.Atoms``: per-sphere data in ``arrays`` (equal-length arrays), free provenance in
``info``, slicing returns a new packing with every array re-mapped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .domains import Domain
from .errors import ParameterError
from . import cellpairs as _cells
from .neighbors import close_pairs

if TYPE_CHECKING:
    import networkx as nx

RESERVED = ("positions", "radii")


class Sphere(NamedTuple):
    """One sphere of a packing: its index, centre (m) and radius (m)."""

    index: int
    position: np.ndarray
    radius: float


class Packing:
    """Spheres in a domain.

    Parameters
    ----------
    positions : array (N, 3)
        Sphere centres (m).
    radii : array (N,)
        Sphere radii (m), finite and > 0.
    domain : Domain
        The region the spheres fill.
    info : dict, optional
        Provenance: packer name and parameters, seed, wall times, porosim version.
        ``info["contact_tolerance"]`` (m) is the default gap for :meth:`contacts`.
    arrays : dict, optional
        Per-sphere arrays with first dimension N (e.g. face membership, temperature).

    Examples
    --------
    >>> import porosim
    >>> cell = porosim.Box(lengths=(1e-4,) * 3, periodic=True)
    >>> p = porosim.Packing(positions=[[5e-5] * 3], radii=[2e-5], domain=cell)
    >>> len(p), round(p.volume_fraction, 4)
    (1, 0.0335)
    """

    def __init__(self, positions: Any, radii: Any, domain: Domain,
                 info: Mapping[str, Any] | None = None,
                 arrays: Mapping[str, Any] | None = None) -> None:
        if not isinstance(domain, Domain):
            raise ParameterError(f"domain={domain!r} is invalid: must be a porosim Domain")
        pos = np.array(positions, dtype=np.float64)
        if pos.size == 0:
            pos = pos.reshape(0, 3)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ParameterError(f"positions has shape {pos.shape}: must be (N, 3)")
        rad = np.array(radii, dtype=np.float64).reshape(-1)
        if len(rad) != len(pos):
            raise ParameterError(f"radii has wrong length: {len(rad)} != {len(pos)} positions")
        self._positions = _frozen(_checked_positions(pos))
        self._radii = _frozen(_checked_radii(rad))
        self.domain = domain
        self.info: dict[str, Any] = dict(info or {})
        self.arrays: dict[str, np.ndarray] = {}
        for name, values in (arrays or {}).items():
            self.set_array(name, values)

    # --- per-sphere data ------------------------------------------------------------
    # The arrays handed out are read-only views (``p.positions[0, 0] = nan`` raises): a
    # change goes through the setters, which check shape, finiteness and radii > 0.
    @property
    def positions(self) -> np.ndarray:
        """Sphere centres (N, 3) (m); a read-only view, assign a new array to change it."""
        return self._positions

    @positions.setter
    def positions(self, value: Any) -> None:
        value = np.array(value, dtype=np.float64)
        if value.shape != self._positions.shape:
            raise ParameterError(f"positions has wrong shape: {value.shape} != {self._positions.shape}")
        self._positions = _frozen(_checked_positions(value))

    @property
    def radii(self) -> np.ndarray:
        """Sphere radii (N,) (m); a read-only view, assign a new array to change it."""
        return self._radii

    @radii.setter
    def radii(self, value: Any) -> None:
        value = np.array(value, dtype=np.float64)
        if value.shape != self._radii.shape:
            raise ParameterError(f"radii has wrong shape: {value.shape} != {self._radii.shape}")
        self._radii = _frozen(_checked_radii(value))

    def set_array(self, name: str, values: Any) -> None:
        """Store a per-sphere array; its first dimension must equal ``len(self)``."""
        if not isinstance(name, str) or not name or name in RESERVED:
            raise ParameterError(f"array name {name!r} is invalid: must be a non-empty string "
                                 f"other than {', '.join(RESERVED)}")
        arr = np.array(values)
        if arr.ndim == 0 or len(arr) != len(self):
            got = 0 if arr.ndim == 0 else len(arr)
            raise ParameterError(f"array {name!r} has wrong length: {got} != {len(self)}")
        self.arrays[name] = arr

    def __len__(self) -> int:
        return len(self._radii)

    def __getitem__(self, index: Any) -> Any:
        """An integer gives a :class:`Sphere`; a slice, index list or mask a new Packing."""
        if isinstance(index, (int, np.integer)):
            i = range(len(self))[int(index)]
            return Sphere(i, self._positions[i].copy(), float(self._radii[i]))
        idx = np.arange(len(self))[index]
        return Packing(self._positions[idx], self._radii[idx], self.domain,
                       info=_copy_info(self.info),
                       arrays={k: v[idx] for k, v in self.arrays.items()})

    def copy(self) -> "Packing":
        """A deep copy (arrays and info copied, domain shared: domains are immutable)."""
        return Packing(self._positions.copy(), self._radii.copy(), self.domain,
                       info=_copy_info(self.info),
                       arrays={k: v.copy() for k, v in self.arrays.items()})

    def extend(self, other: "Packing") -> "Packing":
        """Append the spheres of ``other`` in place; arrays present on one side are zero-filled."""
        if not isinstance(other, Packing):
            raise ParameterError(f"other={other!r} is invalid: must be a Packing")
        if other.domain != self.domain:
            raise ParameterError(f"other.domain={other.domain!r} is invalid: must equal this "
                                 f"packing's domain {self.domain!r} (spheres of one domain may "
                                 "lie outside or overlap in another); re-place them first")
        n, m = len(self), len(other)
        arrays = {}
        for name in list(self.arrays) + [k for k in other.arrays if k not in self.arrays]:
            a = self.arrays.get(name)
            b = other.arrays.get(name)
            ref = a if a is not None else b
            a = np.zeros((n,) + ref.shape[1:], ref.dtype) if a is None else a
            b = np.zeros((m,) + ref.shape[1:], ref.dtype) if b is None else b
            arrays[name] = np.concatenate([a, b])
        self._positions = _frozen(np.concatenate([self._positions, other.positions]))
        self._radii = _frozen(np.concatenate([self._radii, other.radii]))
        self.arrays = arrays
        return self

    def __add__(self, other: "Packing") -> "Packing":
        return self.copy().extend(other)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Packing):
            return NotImplemented
        return (np.array_equal(self._positions, other._positions)
                and np.array_equal(self._radii, other._radii)
                and self.domain == other.domain
                and _equal(self.info, other.info)
                and self.arrays.keys() == other.arrays.keys()
                and all(_equal(self.arrays[k], other.arrays[k]) for k in self.arrays))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        packer = self.info.get("packer")
        extra = f", packer={packer!r}" if packer else ""
        return (f"Packing(n={len(self)}, volume_fraction={self.volume_fraction:.4g}, "
                f"domain={self.domain!r}{extra})")

    # --- geometry -------------------------------------------------------------------
    @property
    def volumes(self) -> np.ndarray:
        """Sphere volumes (N,) (m3)."""
        return 4.0 / 3.0 * math.pi * self._radii**3

    @property
    def volume_fraction(self) -> float:
        """Solid volume inside the domain divided by the domain's volume.

        Spheres fully inside count whole; for spheres that cross a wall, the part inside
        is found by quadrature on the points of a 16³ grid that fall in each sphere.
        """
        if len(self) == 0:
            return 0.0
        inside = self.domain.contains(self._positions, self._radii)
        solid = float(self.volumes[inside].sum())
        cut = np.flatnonzero(~inside)
        if len(cut):
            solid += float((self._inside_fraction(cut) * self.volumes[cut]).sum())
        return solid / self.domain.volume

    def _inside_fraction(self, idx: np.ndarray, n: int = 16, chunk: int = 256) -> np.ndarray:
        """Fraction of each sphere ``idx`` that lies inside the domain (quadrature)."""
        t = (np.arange(n) + 0.5) / n * 2 - 1
        g = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
        g = g[np.einsum("ij,ij->i", g, g) <= 1.0]
        out = np.empty(len(idx))
        for start in range(0, len(idx), chunk):
            k = idx[start:start + chunk]
            pts = (self._positions[k, None, :] + self._radii[k, None, None] * g).reshape(-1, 3)
            ok = self.domain.signed_distance(self.domain.wrap(pts)) <= 0
            out[start:start + chunk] = ok.reshape(len(k), -1).mean(axis=1)
        return out

    def default_tolerance(self) -> float:
        """The gap (m) below which two spheres count as touching by default."""
        tol = self.info.get("contact_tolerance")
        if tol is not None:
            return float(tol)
        return 1e-9 * 2 * float(self._radii.mean()) if len(self) else 0.0

    def contact_pairs(self, tolerance: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Touching pairs ``(i, j, gap)`` with ``i < j`` and gap <= tolerance (m), sorted.

        The array route for large beds (no Python object per contact): 10^6 spheres with
        3 x 10^6 contacts in about a second with numba installed (a cell list,
        :mod:`porosim.cellpairs`), else a k-d tree."""
        tol = self.default_tolerance() if tolerance is None else float(tolerance)
        if not math.isfinite(tol):
            raise ParameterError(f"tolerance={tolerance!r} is invalid: must be finite")
        lo, hi = self.domain.bounds
        if len(self) >= _cells.MIN_SPHERES:  # numba cell list; None where it does not apply
            found = _cells.cell_pairs(self._positions, self._radii, lo, hi, self.domain.periodic, tol)
            if found is not None:
                return found
        return close_pairs(self._positions, self._radii, lo, hi, self.domain.periodic, tol)

    def contacts(self, tolerance: float | None = None) -> nx.Graph:
        """Contact graph: nodes are sphere indices (``radius``), edges touching pairs (``gap``, m).

        Built in bulk (:mod:`porosim.graph`); beyond about 10^6 spheres the arrays of
        :meth:`contact_pairs` are the lighter route.
        """
        from .graph import contact_graph
        return contact_graph(self._radii, *self.contact_pairs(tolerance))

    def overlaps(self, tolerance: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pairs ``(i, j, depth)`` that interpenetrate by more than ``tolerance`` (m).

        A sphere wider than the period of a periodic axis overlaps its own image there: it
        is listed as the pair ``(i, i, 2 r - period)``.
        """
        i, j, gap = self.contact_pairs(-float(tolerance))
        keep = gap < -float(tolerance)
        i, j, depth = i[keep], j[keep], -gap[keep]
        per = np.asarray(self.domain.periodic, bool)
        if per.any() and len(self):
            lo, hi = self.domain.bounds
            own = 2.0 * self._radii - float(np.min((np.asarray(hi) - np.asarray(lo))[per]))
            s = np.flatnonzero(own > float(tolerance)).astype(i.dtype)
            i, j, depth = np.concatenate([i, s]), np.concatenate([j, s]), np.concatenate([depth, own[s]])
        return i, j, depth

    def coordination_numbers(self, tolerance: float | None = None) -> np.ndarray:
        """Number of contacts of each sphere (N,)."""
        i, j, _ = self.contact_pairs(tolerance)
        return np.bincount(np.concatenate([i, j]), minlength=len(self)).astype(np.int64)

    # --- conversions ----------------------------------------------------------------
    def to_dataset(self):
        """The packing as an ``xarray.Dataset`` with CF attributes (see :mod:`porosim.io`)."""
        from .io import packing_to_dataset
        return packing_to_dataset(self)

    @classmethod
    def from_dataset(cls, ds) -> "Packing":
        from .io import packing_from_dataset
        return packing_from_dataset(ds, cls)

    def write(self, path: Any, format: str | None = None, **options) -> None:
        """Write the packing atomically in the format of the suffix: ``.nc`` (netCDF4,
        exact), ``.vtp`` (ParaView), ``.xyz`` (OVITO/ASE), ``.data`` (LAMMPS sphere),
        ``.csv``, ``.npy``; any other suffix is refused (see :mod:`porosim.exchange`)."""
        from .exchange import write
        write(self, path, format, **options)

    @classmethod
    def read(cls, path: Any, format: str | None = None, domain: Domain | None = None) -> "Packing":
        """Read a file written by :meth:`write` (``domain`` for files that hold none)."""
        from .exchange import read
        return read(path, cls, format, domain)

    @classmethod
    def from_array(cls, data: Any, domain: Domain, *, info: dict | None = None) -> "Packing":
        """A packing from a plain (N, 4) array of ``x, y, z, radius`` (m) in ``domain``."""
        from .exchange import from_array
        return from_array(data, domain, cls, info=info)

    def to_image(self, resolution: int = 128, *, partial_volume: bool = False,
                 samples: int = 4, outside: str = "solid"):
        """The voxelised solid as an ``xarray.DataArray`` [z, y, x], coordinates in m
        (see :func:`porosim.image.to_image` for the definition)."""
        from .image import to_image
        return to_image(self, resolution, partial_volume=partial_volume, samples=samples,
                        outside=outside)

    def plot(self, path: Any = None, **options):
        """A matplotlib overview (slab, radius histogram, porosity profile); see
        :func:`porosim.plot.overview`."""
        from .plot import overview
        return overview(self, path, **options)

    def to_atoms(self, symbol: str = "X"):
        """An ``ase.Atoms``: positions in ångström relative to the domain origin,
        radii in ``arrays["radii"]`` (Å), cell and pbc from the domain's bounds."""
        from .io import packing_to_atoms
        return packing_to_atoms(self, symbol)

    @classmethod
    def from_atoms(cls, atoms, domain: Domain | None = None) -> "Packing":
        """Inverse of :meth:`to_atoms`; without ``domain`` it is rebuilt from atoms.info or the cell."""
        from .io import packing_from_atoms
        return packing_from_atoms(atoms, cls, domain)

    def as_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (monty style); :meth:`from_dict` inverts it exactly."""
        from ._version import __version__
        from ._json import encode
        return {"@module": "porosim.packing", "@class": "Packing", "@version": __version__,
                "positions": self._positions.tolist(), "radii": self._radii.tolist(),
                "domain": self.domain.as_dict(), "info": encode(self.info),
                "arrays": {k: encode(v) for k, v in self.arrays.items()}}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Packing":
        from ._json import decode
        return cls(np.array(d["positions"], dtype=float).reshape(-1, 3), d["radii"],
                   Domain.from_dict(d["domain"]), info=decode(d["info"]),
                   arrays={k: decode(v) for k, v in d["arrays"].items()})


def _copy_info(info: dict[str, Any]) -> dict[str, Any]:
    import copy
    return copy.deepcopy(info)


def _checked_positions(pos: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(pos)):
        bad = np.argwhere(~np.isfinite(pos))[:3].tolist()
        raise ParameterError(f"positions contain NaN or infinite values (at [sphere, axis] {bad}): "
                             "must be finite (m)")
    return pos


def _checked_radii(rad: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        bad = rad[~(np.isfinite(rad) & (rad > 0))][:3]
        raise ParameterError(f"radii={bad.tolist()} (first bad values) are invalid: must be "
                             "finite and > 0 (m)")
    return rad


def _frozen(arr: np.ndarray) -> np.ndarray:
    """``arr`` (owned by the packing) marked read-only; views handed out cannot write it."""
    arr.flags.writeable = False
    return arr


def _equal(a: Any, b: Any) -> bool:
    """Exact equality of info values and arrays, NaN equal to NaN (a round trip keeps it)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or a.dtype != b.dtype:
            return False
        return np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if type(a) is not type(b):
        return False
    if isinstance(a, (float, complex, np.floating, np.complexfloating)):
        return a == b or (a != a and b != b)
    return bool(a == b)
