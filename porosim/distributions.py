"""Radius laws: any frozen ``scipy.stats`` continuous distribution, optionally truncated.

This is the analogue of Matlab's ``makedist``/``truncate``. Radii are in metres. A law
whose support reaches below zero is accepted only if it puts no more than
``NEGATIVE_MASS_LIMIT`` of its probability there, and is then truncated at zero; otherwise
it is an error that asks for an explicit ``low``.
"""

from __future__ import annotations

import functools
import math
import sys
from typing import Any

import numpy as np

from .validate import check_positive, check_real
from .errors import ParameterError

NEGATIVE_MASS_LIMIT = 1e-9


def _stats():
    """``scipy.stats``, imported on first use (it takes seconds; ``import porosim`` must not)."""
    import scipy.stats
    return scipy.stats


def is_frozen_law(obj: Any) -> bool:
    """Whether ``obj`` is a frozen scipy.stats continuous distribution."""
    if "scipy.stats" not in sys.modules:  # then no frozen law can exist yet
        return False
    from scipy.stats._distn_infrastructure import rv_continuous_frozen
    return isinstance(obj, rv_continuous_frozen)


class RadiusDistribution:
    """A law of sphere radii (m).

    Parameters
    ----------
    law : frozen scipy.stats continuous distribution
        e.g. ``scipy.stats.weibull_min(3.55, scale=15.7e-6)``.
    low, high : float, optional
        Truncate the law to ``[low, high]`` (m); samples then follow the conditional law.

    Examples
    --------
    >>> import scipy.stats, numpy as np
    >>> d = RadiusDistribution(scipy.stats.norm(10e-6, 2e-6), low=5e-6, high=15e-6)
    >>> r = d.sample(1000, np.random.default_rng(0))
    >>> bool(r.min() >= 5e-6 and r.max() <= 15e-6)
    True
    """

    def __init__(self, law: Any, low: float | None = None, high: float | None = None) -> None:
        if not is_frozen_law(law):
            raise ParameterError(
                f"law={law!r} is invalid: must be a frozen scipy.stats continuous distribution, "
                "e.g. scipy.stats.uniform(loc=1e-5, scale=1e-5)")
        self.law = law
        a, b = (float(v) for v in law.support())
        self.low_given = None if low is None else check_positive("low", low, allow_zero=True)
        self.high_given = None if high is None else check_positive("high", high)
        lo = a if low is None else max(a, self.low_given)
        hi = b if high is None else min(b, self.high_given)
        if not lo < hi:
            raise ParameterError(
                f"low={low!r}, high={high!r} are invalid for a law with support [{a}, {b}]: "
                "the truncation interval must overlap the support and have low < high")
        if lo < 0:
            negative = float(law.cdf(0.0))
            if negative > NEGATIVE_MASS_LIMIT:
                raise ParameterError(
                    f"radii law {_describe(law)} has negative support: it puts probability "
                    f"{negative:.3g} on radii <= 0; truncate it with low=... (>= 0)")
            lo = 0.0
        self._lo, self._hi = lo, hi
        self._cdf_lo = float(law.cdf(lo))
        self._cdf_hi = float(law.cdf(hi))
        self._mass = self._cdf_hi - self._cdf_lo
        if not self._mass > 0:
            raise ParameterError(
                f"low={low!r}, high={high!r} are invalid: the law puts no probability on [{lo}, {hi}]")
        self._truncated = lo > a or hi < b

    # --- the law --------------------------------------------------------------------
    @property
    def support(self) -> tuple[float, float]:
        """``(low, high)`` of the radii (m), after truncation."""
        return self._lo, self._hi

    @property
    def truncated(self) -> bool:
        return self._truncated

    def pdf(self, x: Any) -> np.ndarray:
        """Probability density (1/m) of the (truncated) law."""
        x = np.asarray(x, dtype=float)
        inside = (x >= self._lo) & (x <= self._hi)
        return np.where(inside, self.law.pdf(x) / self._mass, 0.0)

    def cdf(self, x: Any) -> np.ndarray:
        """Cumulative distribution of the (truncated) law."""
        x = np.asarray(x, dtype=float)
        c = (self.law.cdf(np.clip(x, self._lo, self._hi)) - self._cdf_lo) / self._mass
        return np.clip(c, 0.0, 1.0)

    def ppf(self, q: Any) -> np.ndarray:
        """Quantile function (m) of the (truncated) law."""
        q = np.asarray(q, dtype=float)
        x = self.law.ppf(self._cdf_lo + q * self._mass)
        return np.clip(x, self._lo, self._hi)

    @functools.cached_property
    def mean(self) -> float:
        """Mean radius (m)."""
        if not self._truncated:
            return float(self.law.mean())
        return float(self.law.expect(lambda x: x, lb=self._lo, ub=self._hi, conditional=True))

    @functools.cached_property
    def std(self) -> float:
        """Standard deviation of the radius (m)."""
        if not self._truncated:
            return float(self.law.std())
        m2 = float(self.law.expect(lambda x: x * x, lb=self._lo, ub=self._hi, conditional=True))
        return math.sqrt(max(m2 - self.mean**2, 0.0))

    @functools.cached_property
    def mean_volume(self) -> float:
        """Mean sphere volume 4/3 π E[r³] (m3)."""
        m3 = float(self.law.expect(lambda x: x**3, lb=self._lo, ub=self._hi, conditional=True))
        return 4.0 / 3.0 * math.pi * m3

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``n`` radii (m), all > 0, drawn by inverse transform of the (truncated) law."""
        rng = np.random.default_rng(rng)
        n = int(n)
        if n < 0:
            raise ParameterError(f"n={n} is invalid: must be >= 0")
        r = self.ppf(rng.random(n))
        bad = ~(r > 0)
        while bad.any():  # only if the law has an atom at 0 after truncation at 0
            r[bad] = self.ppf(rng.random(int(bad.sum())))
            bad = ~(r > 0)
        return r

    # --- serialisation --------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        return {"@module": type(self).__module__, "@class": type(self).__name__,
                "law": self.law.dist.name, "args": [float(a) for a in self.law.args],
                "kwds": {k: float(v) for k, v in self.law.kwds.items()},
                "low": self.low_given, "high": self.high_given}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RadiusDistribution":
        if d.get("@class") == "FixedRadius":
            return FixedRadius(d["radius"])
        law = getattr(_stats(), d["law"])(*d["args"], **d["kwds"])
        return cls(law, low=d["low"], high=d["high"])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RadiusDistribution) and self.as_dict() == other.as_dict()

    def __repr__(self) -> str:
        trunc = f", low={self._lo!r}, high={self._hi!r}" if self._truncated else ""
        return f"RadiusDistribution({_describe(self.law)}{trunc})"


class FixedRadius(RadiusDistribution):
    """Every sphere has the same radius (m): a monodisperse packing."""

    def __init__(self, radius: float) -> None:
        self.radius = check_positive("radius", radius)
        self._lo = self._hi = self.radius
        self._truncated = False

    support = property(lambda self: (self.radius, self.radius))
    mean = property(lambda self: self.radius)
    std = property(lambda self: 0.0)
    mean_volume = property(lambda self: 4.0 / 3.0 * math.pi * self.radius**3)

    def pdf(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.where(x == self.radius, np.inf, 0.0)

    def cdf(self, x: Any) -> np.ndarray:
        return (np.asarray(x, dtype=float) >= self.radius).astype(float)

    def ppf(self, q: Any) -> np.ndarray:
        return np.full(np.shape(q), self.radius)

    def sample(self, n: int, rng: Any = None) -> np.ndarray:
        if int(n) < 0:
            raise ParameterError(f"n={n} is invalid: must be >= 0")
        return np.full(int(n), self.radius)

    def as_dict(self) -> dict[str, Any]:
        return {"@module": type(self).__module__, "@class": "FixedRadius", "radius": self.radius}

    def __repr__(self) -> str:
        return f"FixedRadius({self.radius!r})"


def _describe(law: Any) -> str:
    args = [repr(a) for a in law.args] + [f"{k}={v!r}" for k, v in law.kwds.items()]
    return f"scipy.stats.{law.dist.name}({', '.join(args)})"


# --- named shortcuts (registered in the "distributions" group) -------------------------
def uniform(low: float, high: float) -> RadiusDistribution:
    """Radii uniform on ``[low, high]`` (m)."""
    low = check_positive("low", low)
    high = check_positive("high", high)
    if not high > low:
        raise ParameterError(f"high={high!r} is invalid: must be > low={low!r}")
    return RadiusDistribution(_stats().uniform(loc=low, scale=high - low))


def normal(mean: float, std: float, low: float | None = None,
           high: float | None = None) -> RadiusDistribution:
    """Normal radii (m); truncate with ``low``/``high`` if the law reaches below zero."""
    mean, std = check_real("mean", mean), check_positive("std", std)
    return RadiusDistribution(_stats().norm(loc=mean, scale=std), low=low, high=high)


def lognormal(mean: float, std: float, low: float | None = None,
              high: float | None = None) -> RadiusDistribution:
    """Log-normal radii with the given arithmetic ``mean`` and ``std`` (m)."""
    mean, std = check_positive("mean", mean), check_positive("std", std)
    s2 = math.log1p((std / mean) ** 2)
    law = _stats().lognorm(s=math.sqrt(s2), scale=mean / math.sqrt(1.0 + (std / mean) ** 2))
    return RadiusDistribution(law, low=low, high=high)


def weibull(shape: float, scale: float, low: float | None = None,
            high: float | None = None) -> RadiusDistribution:
    """Weibull radii, ``scipy.stats.weibull_min(shape, scale=scale)`` (m)."""
    shape, scale = check_positive("shape", shape), check_positive("scale", scale)
    return RadiusDistribution(_stats().weibull_min(shape, scale=scale), low=low, high=high)


def gamma(shape: float, scale: float, low: float | None = None,
          high: float | None = None) -> RadiusDistribution:
    """Gamma radii, ``scipy.stats.gamma(shape, scale=scale)`` (m)."""
    shape, scale = check_positive("shape", shape), check_positive("scale", scale)
    return RadiusDistribution(_stats().gamma(shape, scale=scale), low=low, high=high)


def exponential(scale: float, loc: float = 0.0, low: float | None = None,
                high: float | None = None) -> RadiusDistribution:
    """Exponential radii ``loc + Exp(scale)`` (m)."""
    scale = check_positive("scale", scale)
    loc = check_positive("loc", loc, allow_zero=True)
    return RadiusDistribution(_stats().expon(loc=loc, scale=scale), low=low, high=high)


def as_radius_law(radii: Any) -> RadiusDistribution:
    """``radii`` as a :class:`RadiusDistribution`: one is returned as is, a frozen
    scipy.stats continuous law is wrapped (untruncated). Names need parameters: build
    those with ``porosim.distribution(name, **params)``."""
    if isinstance(radii, RadiusDistribution):
        return radii
    if is_frozen_law(radii):
        return RadiusDistribution(radii)
    raise ParameterError(
        f"radii={radii!r} is invalid: must be a porosim RadiusDistribution, e.g. "
        "porosim.distribution('uniform', low=2e-5, high=4e-5), or a frozen scipy.stats "
        "continuous law, e.g. scipy.stats.weibull_min(3.55, scale=15.7e-6)")


def constant(radius: float) -> FixedRadius:
    """Every radius equal to ``radius`` (m)."""
    return FixedRadius(radius)
