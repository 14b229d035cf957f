"""Validators for constructor keywords (scikit-learn style): the public plugin-author API.

Each returns the validated value and raises :class:`~porosim.errors.ParameterError`
(a ``ValueError``) with a message ``"name=value is invalid: must be ..."``, so a plugin's
errors read like the core's.

>>> from porosim.validate import check_positive
>>> check_positive("gain", 2)
2.0
>>> check_positive("gain", -1)
Traceback (most recent call last):
...
porosim.errors.ParameterError: gain=-1 is invalid: must be > 0
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .errors import ParameterError


def _fail(name: str, value: Any, must: str) -> ParameterError:
    return ParameterError(f"{name}={value!r} is invalid: must be {must}")


def check_real(name: str, value: Any) -> float:
    """A finite real number (not a bool, a string or bytes: ``"0.3"`` is refused)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise _fail(name, value, "a finite real number, not " + type(value).__name__)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise _fail(name, value, "a real number") from None
    if not math.isfinite(x):
        raise _fail(name, value, "a finite real number")
    return x


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0 with ``allow_zero``)."""
    x = check_real(name, value)
    if x < 0 or (x == 0 and not allow_zero):
        raise _fail(name, value, ">= 0" if allow_zero else "> 0")
    return x


def check_fraction(name: str, value: Any, *, low: float = 0.0, high: float = 1.0,
                   inclusive: bool = False) -> float:
    """A number in the open interval (low, high), or closed with ``inclusive``."""
    x = check_real(name, value)
    ok = low <= x <= high if inclusive else low < x < high
    if not ok:
        interval = f"[{low}, {high}]" if inclusive else f"in ({low}, {high})"
        raise _fail(name, value, f"in {interval}" if inclusive else interval)
    return x


def check_int(name: str, value: Any, *, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """An integer, optionally bounded (inclusive)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise _fail(name, value, "an integer")
    value = int(value)
    if minimum is not None and value < minimum:
        raise _fail(name, value, f"an integer >= {minimum}")
    if maximum is not None and value > maximum:
        raise _fail(name, value, f"an integer <= {maximum}")
    return value


def check_seed(name: str, value: Any) -> int | np.random.Generator | None:
    """A random seed: None, a non-negative integer (not a bool) or a ``numpy.random.Generator``."""
    if value is None or isinstance(value, np.random.Generator):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(name, value, "None, a non-negative integer or a numpy.random.Generator")
    if value < 0:
        raise _fail(name, value, "a non-negative integer (or None, or a numpy.random.Generator)")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """``True`` or ``False`` (numpy bools too; not 0, 1 or strings)."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(name, value, "True or False")
    return bool(value)


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """One of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise _fail(name, value, "one of " + ", ".join(repr(c) for c in choices))
    return value


def check_vector(name: str, value: Any, *, length: int = 3, positive: bool = False,
                 allow_zero: bool = False) -> np.ndarray:
    """A sequence of ``length`` finite reals, optionally all > 0."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(name, value, f"a sequence of {length} real numbers") from None
    if arr.shape != (length,):
        raise _fail(name, value, f"a sequence of {length} real numbers")
    if not np.all(np.isfinite(arr)):
        raise _fail(name, value, "finite")
    if positive and (np.any(arr < 0) or (not allow_zero and np.any(arr == 0))):
        raise _fail(name, value, f"{length} numbers " + (">= 0" if allow_zero else "> 0"))
    return arr


def check_flags(name: str, value: Any, *, length: int = 3) -> tuple[bool, ...]:
    """A bool or a sequence of ``length`` bools."""
    if isinstance(value, (bool, np.bool_)):
        return (bool(value),) * length
    if not isinstance(value, Sequence) or len(value) != length or not all(
            isinstance(v, (bool, np.bool_)) for v in value):
        raise _fail(name, value, f"a bool or a sequence of {length} bools")
    return tuple(bool(v) for v in value)


def as_points(points: Any, name: str = "points") -> np.ndarray:
    """``points`` as a float64 array of shape (N, 3) (one point (3,) becomes (1, 3))."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ParameterError(f"{name} has shape {arr.shape}: must be (N, 3)")
    return arr


def check_inside(packing: Any, packer: str) -> Any:
    """Return ``packing`` if every sphere lies wholly inside its domain
    (``Domain.contains``), else raise :class:`~porosim.errors.PackingError` naming the
    packer, how many spheres are out and the first of them: a packer's last check of its
    result, so no packer returns impossible geometry."""
    from .errors import PackingError
    if len(packing) == 0:
        return packing
    inside = np.asarray(packing.domain.contains(packing.positions, packing.radii), bool)
    if not inside.all():
        bad = np.flatnonzero(~inside)
        k = int(bad[0])
        raise PackingError(
            f"{packer} produced {len(bad)} of {len(packing)} spheres not inside "
            f"{packing.domain!r} (first: sphere {k}, centre {packing.positions[k].tolist()} m, "
            f"radius {float(packing.radii[k])!r} m); this is a bug of the packer")
    return packing


__all__ = ["as_points", "check_real", "check_positive", "check_fraction", "check_int", "check_seed", "check_bool",
           "check_choice", "check_vector", "check_flags", "check_inside"]
