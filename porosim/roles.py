"""The abstract roles plugins implement: :class:`Packer` and :class:`Solver`.

Parameters are explicit constructor keywords, validated at construction and stored as
attributes of the same name (scikit-learn style), so :meth:`get_params` can list them.
"""

from __future__ import annotations

import abc
import functools
import inspect
import time
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from . import _json
from ._version import __version__
from .distributions import as_radius_law
from .domains import Domain
from .errors import OutputMissingError, ParameterError
from ._compile_notice import CompileNotice
from .validate import check_seed


if TYPE_CHECKING:  # a solver's plugin imports xarray; the core imports it where used
    import xarray as xr


def _describe(value: Any) -> Any:
    """A JSON-storable description of a parameter value (objects by ``as_dict`` or repr)."""
    if isinstance(value, (list, tuple)):
        return type(value)(_describe(v) for v in value)
    if isinstance(value, dict):
        return {k: _describe(v) for k, v in value.items()}
    if hasattr(value, "as_dict"):
        try:
            return value.as_dict()
        except Exception:
            return repr(value)
    try:
        _json.encode(value)
        return value
    except TypeError:
        return repr(value)


@functools.lru_cache(maxsize=None)
def _init_keywords(cls) -> tuple[str, ...]:
    """The keyword parameters of ``cls.__init__``, in order (once per class: reading the
    signature cost more than a small packing's bookkeeping)."""
    sig = inspect.signature(cls.__init__)
    return tuple(k for k, p in sig.parameters.items()
                 if k != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))


class _Configurable:
    name: ClassVar[str] = ""
    quantities: ClassVar[dict[str, str]] = {}
    """Dimension of each dimensional parameter (a key of :data:`porosim.units.DIMENSIONS`,
    e.g. ``{"duration": "time", "laser_radius": "length"}``): a scene file's ``"1 ms"``
    given for a length is then refused with the accepted units. Optional."""

    def get_params(self) -> dict[str, Any]:
        """The constructor keywords and their current values."""
        return {k: getattr(self, k) for k in _init_keywords(type(self)) if hasattr(self, k)}

    def describe_params(self) -> dict[str, Any]:
        return {k: _describe(v) for k, v in self.get_params().items()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


class Packer(_Configurable, abc.ABC):
    """Fills a domain with spheres whose radii follow a law.

    Subclasses set ``name`` and implement :meth:`_pack`; :meth:`pack` handles the seed,
    coerces the radius law, times the work and records provenance in ``info``.
    """

    def pack(self, domain, radii, *, seed: int | np.random.Generator | None = None,
             progress: bool = False):
        """Pack ``domain`` with spheres drawn from ``radii``; returns a :class:`Packing`.

        ``radii`` is a :class:`RadiusDistribution` or a frozen scipy.stats law.
        The same integer ``seed`` gives the same packing.
        """
        if not isinstance(domain, Domain):
            raise ParameterError(f"domain={domain!r} is invalid: must be a porosim Domain "
                                 "(e.g. porosim.domain('box', lengths=(L, L, L)))")
        law = as_radius_law(radii)
        seed = check_seed("seed", seed)
        rng = np.random.default_rng(seed)
        start = time.perf_counter()
        with CompileNotice(self.name):
            packing = self._pack(domain, law, rng, bool(progress))
        wall = time.perf_counter() - start
        packing.info.update({
            "packer": self.name,
            "parameters": self.describe_params(),
            "radii": _describe(law),
            "seed": int(seed) if isinstance(seed, (int, np.integer)) else None,
            "porosim_version": __version__,
            "wall_time": wall,
        })
        return packing

    @abc.abstractmethod
    def _pack(self, domain, radii, rng: np.random.Generator, progress: bool):
        """Do the packing; return a :class:`Packing` (info may hold stage details)."""


class Solver(_Configurable, abc.ABC):
    """Simulates some physics on a packing.

    ``effects`` maps each effect the solver can simulate to the names of the outputs it
    yields (like an ASE calculator's ``implemented_properties``). The promise is enforced:
    :meth:`run` raises :class:`~porosim.errors.OutputMissingError` when the Dataset of
    :meth:`_run` lacks an output of a requested effect.

    ``writers`` maps the file formats the solver's results can be written in (the names
    a scene file's ``[output] formats`` may give, e.g. ``"vti"``) to a function
    ``write(dataset, path)`` or its ``"module:function"`` string; the function writes the
    file atomically. Optional.
    """

    effects: ClassVar[dict[str, tuple[str, ...]]] = {}
    writers: ClassVar[dict[str, Any]] = {}

    def outputs(self, effects: Any = None) -> tuple[str, ...]:
        """Names of the Dataset variables that ``effects`` produce."""
        effects = self.check_effects(effects)
        seen: dict[str, None] = {}
        for e in effects:
            seen.update(dict.fromkeys(self.effects[e]))
        return tuple(seen)

    def check_effects(self, effects: Any = None) -> tuple[str, ...]:
        if effects is None:
            return tuple(self.effects)
        if isinstance(effects, str):
            effects = (effects,)
        effects = tuple(effects)
        unknown = [e for e in effects if e not in self.effects]
        if unknown:
            raise ParameterError(f"effects={list(effects)!r} is invalid for solver {self.name!r}: "
                                 f"{unknown} not among {sorted(self.effects)}")
        if not effects:
            raise ParameterError("effects=[] is invalid: ask for at least one effect")
        return effects

    def check(self, effects: Any = None, domain: Any = None) -> tuple[str, ...]:
        """Whether this solver, as configured, can run ``effects`` on ``domain``; cheap.

        A :class:`~porosim.Scene` and ``porosim run`` call it for every needed solver
        before any packing is built or any solver runs (``domain`` is None when it is not
        known yet), and :meth:`run` calls it first. Raise
        :class:`~porosim.errors.ParameterError` for options that do not suit the effects
        or the domain (e.g. a periodic-only drive on a walled axis). Nothing expensive:
        no packing is there yet. The default checks the effect names. Returns the effects.
        """
        return self.check_effects(effects)

    def plan(self, effects: Any = None) -> list[str]:
        """Human-readable list of the terms that :meth:`run` will assemble (nothing runs)."""
        return list(self.check_effects(effects))

    def run(self, packing, effects: Any = None, *, progress: bool = False) -> xr.Dataset:
        """Simulate ``effects`` on ``packing``; returns an ``xarray.Dataset`` with CF attributes."""
        effects = self.check(self.check_effects(effects), getattr(packing, "domain", None))
        start = time.perf_counter()
        with CompileNotice(self.name):
            ds = self._run(packing, effects, bool(progress))
        wall = time.perf_counter() - start
        missing = [name for name in self.outputs(effects) if name not in ds.variables]
        if missing:
            raise OutputMissingError(
                f"solver {self.name!r} ({type(self).__name__}) promised output(s) "
                f"{', '.join(map(repr, missing))} for effects {', '.join(effects)} (its "
                f"'effects' table), but the Dataset it returned lacks them; it has: "
                f"{', '.join(map(str, ds.variables)) or '(nothing)'}")
        ds.attrs.update({
            "solver": self.name,
            "effects": ",".join(effects),
            "parameters": _json.dumps(self.describe_params()),
            "porosim_version": __version__,
            "wall_time": wall,
        })
        return ds

    @abc.abstractmethod
    def _run(self, packing, effects: tuple[str, ...], progress: bool) -> xr.Dataset:
        """Do the simulation of ``effects`` only."""
