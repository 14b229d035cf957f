"""Spatial densities f(x, y, z) of sphere centres (1/m3), as the grid-compact filter uses.

A density is a product of per-axis laws (uniform, normal, exponential along an axis) and,
optionally, an arbitrary vectorised callable. :meth:`SpatialDensity.normalized` returns
the density normalised over a domain (it integrates to one over the domain's volume):
analytically for axis laws on a box, by quadrature on a grid otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .validate import check_choice, check_positive, check_real
from .domains import AXES, Box, Domain, as_points
from .errors import ParameterError

QUADRATURE_CELLS = 48  # per axis, for densities that cannot be normalised analytically


class SpatialDensity:
    """Unnormalised density of sphere centres.

    Build with :func:`uniform`, :func:`normal`, :func:`exponential`, :func:`product` or
    :func:`from_callable` (names ``uniform``, ``normal``, ``exponential``, ``product``,
    ``callable`` in the ``densities`` registry group); multiply two with ``*``.
    """

    def __init__(self, factors: tuple[tuple[int, str, dict[str, Any]], ...] = (),
                 function: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self._factors = tuple(factors)
        self.function = function

    # --- evaluation -----------------------------------------------------------------
    def laws(self, domain: Domain | None = None) -> list[tuple[int, Any]]:
        """The per-axis factors as ``(axis index, frozen scipy.stats law)``."""
        import scipy.stats  # on first use: ``import porosim`` stays fast
        out = []
        for axis, kind, p in self._factors:
            if kind == "normal":
                out.append((axis, scipy.stats.norm(p["mean"], p["std"])))
            else:  # exponential
                origin = p["origin"]
                if origin is None:
                    origin = 0.0 if domain is None else float(domain.bounds[0][axis])
                out.append((axis, scipy.stats.expon(loc=origin, scale=p["scale"])))
        return out

    @property
    def factors(self) -> list[tuple[int, Any]]:
        return self.laws()

    def evaluate(self, points: Any, domain: Domain | None = None) -> np.ndarray:
        """Unnormalised density at ``points`` (N, 3)."""
        points = as_points(points)
        value = np.ones(len(points))
        for axis, law in self.laws(domain):
            value *= law.pdf(points[:, axis])
        if self.function is not None:
            f = np.asarray(self.function(points), dtype=float)
            if f.shape != (len(points),):
                raise ParameterError(
                    f"density function returned shape {f.shape}: must be ({len(points)},)")
            if not np.all(np.isfinite(f)) or np.any(f < 0):
                raise ParameterError("density function must return finite values >= 0")
            value *= f
        return value

    __call__ = evaluate

    def integral(self, domain: Domain) -> float:
        """Integral of the unnormalised density over ``domain``."""
        if isinstance(domain, Box) and self.function is None:
            lo, hi = domain.bounds
            total = domain.volume
            for axis, law in self.laws(domain):
                total *= (law.cdf(hi[axis]) - law.cdf(lo[axis])) / (hi[axis] - lo[axis])
            return float(total)
        pts, weight = _quadrature_points(domain)
        return float(self.evaluate(pts, domain).sum() * weight)

    def normalized(self, domain: Domain) -> Callable[[np.ndarray], np.ndarray]:
        """The density normalised over ``domain`` (integrates to 1), zero outside it."""
        z = self.integral(domain)
        if not z > 0:
            raise ParameterError(f"density {self!r} integrates to {z} over {domain!r}: must be > 0")

        def pdf(points: Any) -> np.ndarray:
            points = as_points(points)
            inside = domain.signed_distance(points) <= 0
            return np.where(inside, self.evaluate(points, domain) / z, 0.0)

        return pdf

    def maximum(self, domain: Domain) -> float:
        """Largest value of the normalised density over ``domain`` (on a fine grid)."""
        pts, _ = _quadrature_points(domain, cells=96)
        return float(self.normalized(domain)(pts).max())

    # --- algebra and description -----------------------------------------------------
    def __mul__(self, other: "SpatialDensity") -> "SpatialDensity":
        if not isinstance(other, SpatialDensity):
            return NotImplemented
        if self.function is not None and other.function is not None:
            f, g = self.function, other.function
            function = lambda p: f(p) * g(p)  # noqa: E731
        else:
            function = self.function or other.function
        return SpatialDensity(self._factors + other._factors, function)

    def as_dict(self) -> dict[str, Any]:
        if self.function is not None:
            raise ParameterError("a density built from a Python callable cannot be serialised")
        return {"@class": "SpatialDensity",
                "factors": [{"axis": AXES[a], "kind": k, **p} for a, k, p in self._factors]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SpatialDensity":
        out = uniform()
        for f in d["factors"]:
            f = dict(f)
            kind, axis = f.pop("kind"), f.pop("axis")
            out = out * (normal(axis, **f) if kind == "normal" else exponential(axis, **f))
        return out

    def __repr__(self) -> str:
        parts = [f"{k}({AXES[a]}, " + ", ".join(f"{n}={v!r}" for n, v in p.items()) + ")"
                 for a, k, p in self._factors]
        if self.function is not None:
            parts.append(f"callable({getattr(self.function, '__name__', 'f')})")
        return "SpatialDensity(" + (" * ".join(parts) or "uniform") + ")"


def _quadrature_points(domain: Domain, cells: int = QUADRATURE_CELLS) -> tuple[np.ndarray, float]:
    """Midpoints of a regular grid over the domain's bounds that lie inside it, and the cell volume."""
    lo, hi = domain.bounds
    axes = [lo[a] + (np.arange(cells) + 0.5) * (hi[a] - lo[a]) / cells for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = grid[domain.signed_distance(grid) <= 0]
    return inside, float(np.prod((hi - lo) / cells))


def _axis(axis: Any) -> int:
    return AXES.index(check_choice("axis", axis, AXES))


def uniform() -> SpatialDensity:
    """Centres uniform over the domain."""
    return SpatialDensity()


def normal(axis: str, mean: float, std: float) -> SpatialDensity:
    """Centres normal along ``axis`` with ``mean`` and ``std`` (m), uniform across it."""
    return SpatialDensity(((_axis(axis), "normal",
                            {"mean": check_real("mean", mean), "std": check_positive("std", std)}),))


def exponential(axis: str, scale: float, origin: float | None = None) -> SpatialDensity:
    """Centres with density ∝ exp(-(t - origin)/scale) along ``axis`` (m).

    ``origin`` defaults to the domain's low end along that axis.
    """
    origin = None if origin is None else check_real("origin", origin)
    return SpatialDensity(((_axis(axis), "exponential",
                            {"scale": check_positive("scale", scale), "origin": origin}),))


def product(factors: Any) -> SpatialDensity:
    """The product of several densities."""
    out = uniform()
    for f in factors:
        if not isinstance(f, SpatialDensity):
            raise ParameterError(f"factors contains {f!r}: must be SpatialDensity objects")
        out = out * f
    return out


def from_callable(function: Callable[[np.ndarray], np.ndarray]) -> SpatialDensity:
    """Any vectorised ``function(points (N, 3)) -> (N,)`` of values >= 0."""
    if not callable(function):
        raise ParameterError(f"function={function!r} is invalid: must be callable")
    return SpatialDensity(function=function)
