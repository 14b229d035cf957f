"""Built-in cases ``case(seed=..., **knobs)``: pack a domain, or run a solver on a packing.
Dataclasses: picklable for Dask workers, and their fields identify them in resume keys."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any, Mapping

import numpy as np

import porosim
from ..errors import ParameterError

#: what a :class:`PackerCase` computes besides the numeric keys of ``packing.info``
PACKER_OUTPUTS = {"volume_fraction": "solid volume fraction", "spheres": "number of spheres",
                  "ks_distance": "Kolmogorov-Smirnov distance of the packed radii from the law",
                  "coordination": "mean coordination number"}


def _named(spec: Any, make: Any, what: str) -> Any:
    """``make(spec)``, or ``make(name, **keywords)`` for a table ``{"name": ..., **keywords}``."""
    if isinstance(spec, Mapping) and "name" not in spec:
        raise ParameterError(f"{what}={dict(spec)!r} is invalid: a table needs a 'name', e.g. {{'name': 'box', ...}}")
    return make(spec["name"], **{k: v for k, v in spec.items() if k != "name"}) if isinstance(spec, Mapping) else make(spec)


def _settings(knobs: Mapping[str, list]):
    return (dict(zip(knobs, combo)) for combo in itertools.product(*knobs.values()))


@dataclasses.dataclass
class PackerCase:
    """Pack ``domain`` with ``radii`` (objects or tables ``{"name": "box", ...}``) by
    ``porosim.packer(packer, **params, **knobs)``; ``outputs``: names of :data:`PACKER_OUTPUTS`
    or numeric keys of ``packing.info``. The wall time is the packer's (``info["wall_time"]``).
    """

    packer: Any
    domain: Any
    radii: Any
    params: Mapping = dataclasses.field(default_factory=dict)
    outputs: tuple = ("volume_fraction", "ks_distance", "spheres")

    def check(self, knobs: Mapping[str, list]) -> None:
        """Build the domain, the law and the packer of every setting: bad values raise."""
        _named(self.domain, porosim.domain, "domain"), _named(self.radii, porosim.distribution, "radii")
        for point in _settings(knobs):
            porosim.packer(self.packer, **{**self.params, **point})

    def pack(self, seed: int = 0, **knobs: Any):
        """The packing of one setting and seed, and its radius law."""
        law = _named(self.radii, porosim.distribution, "radii")
        packer = porosim.packer(self.packer, **{**self.params, **knobs})
        return packer.pack(_named(self.domain, porosim.domain, "domain"), law, seed=seed), law

    def __call__(self, seed: int = 0, **knobs: Any) -> dict:
        p, law = self.pack(seed, **knobs)
        out = {name: (_metric(p, law, name), "1", PACKER_OUTPUTS.get(name, name)) for name in self.outputs}
        return {**out, "wall_time": float(p.info["wall_time"])}


def _metric(p, law, name: str) -> float:
    """One output of a :class:`PackerCase`."""
    if name in ("volume_fraction", "spheres"):
        return float(p.volume_fraction if name == "volume_fraction" else len(p))
    if name in ("ks_distance", "coordination") and not len(p):
        return np.nan
    if name == "ks_distance":
        import scipy.stats
        return float(scipy.stats.kstest(p.radii, law.cdf).statistic)
    if name == "coordination":
        return float(np.mean(p.coordination_numbers()))
    value = p.info.get(name)
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value)
    numeric = [k for k, v in p.info.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    raise ParameterError(f"output {name!r} is invalid for a packer case: must be one of {', '.join(PACKER_OUTPUTS)} "
                         f"or a numeric key of packing.info ({', '.join(numeric)})")


@dataclasses.dataclass
class SolverCase:
    """Run ``porosim.solver(solver, **params, **knobs)`` for ``effects`` on ``packing``: a
    :class:`~porosim.Packing`, a file (read for every case) or a :class:`PackerCase` (packed
    with the case's seed). ``outputs``: 0-d variables (with their units) or numeric attributes
    of the result (default: every 0-d variable). The wall time is the solver's, not packing.

    >>> one = porosim.Packing([[5e-5] * 3], [2e-5], porosim.domain("box", lengths=[1e-4] * 3))
    >>> SolverCase("lbm", one).check({"resolution": [8, 16], "tau": [1.5, 0.1]})
    Traceback (most recent call last):
    ...
    porosim.errors.ParameterError: tau=0.1 is invalid: must be > 0.5
    """

    solver: Any
    packing: Any
    params: Mapping = dataclasses.field(default_factory=dict)
    effects: Any = None
    outputs: tuple | None = None

    def check(self, knobs: Mapping[str, list]) -> None:
        """Build the solver of every setting and check the effects: bad values raise."""
        for point in _settings(knobs):
            porosim.solver(self.solver, **{**self.params, **point}).check_effects(self.effects)

    def __call__(self, seed: int = 0, **knobs: Any) -> dict:
        packing = self.packing.pack(seed)[0] if isinstance(self.packing, PackerCase) else self.packing
        packing = packing if isinstance(packing, porosim.Packing) else porosim.Packing.read(packing)
        ds = porosim.solver(self.solver, **{**self.params, **knobs}).run(packing, self.effects)
        out: dict[str, Any] = {"wall_time": float(ds.attrs["wall_time"])}
        for n in self.outputs or [n for n, v in ds.data_vars.items() if v.ndim == 0 and v.dtype.kind in "biuf"]:
            if n in ds.data_vars and ds[n].ndim == 0:
                out[n] = (float(ds[n]), ds[n].attrs.get("units", "1"), ds[n].attrs.get("long_name", n))
            elif n in ds.attrs:
                out[n] = float(ds.attrs[n])
            else:
                raise ParameterError(f"output {n!r} is not a 0-d variable or an attribute of the {self.solver!r} "
                                     f"result: it has {', '.join(ds.data_vars)} and attributes {', '.join(ds.attrs)}")
        return out


def example_quadrature(n: int, seed: int = 0, rule: str = "stratified") -> dict:
    """pi = integral of 4 / (1 + x^2) on [0, 1] with ``n`` cells, ``rule="midpoint"`` (error ~ n^-2)
    or ``"stratified"`` (a random point per cell, error ~ n^-1.5): a cheap case to try sweeps on.

    >>> round(example_quadrature(100, rule="midpoint")["integral"], 8)
    3.14160099
    """
    if int(n) < 1:
        raise ParameterError(f"n={n!r} is invalid: must be >= 1")
    if rule not in ("midpoint", "stratified"):
        raise ParameterError(f"rule={rule!r} is invalid: must be 'midpoint' or 'stratified'")
    shift = 0.5 if rule == "midpoint" else np.random.default_rng(seed).random(int(n))
    x = (np.arange(int(n)) + shift) / int(n)
    return {"integral": float(np.mean(4.0 / (1.0 + x * x)))}
