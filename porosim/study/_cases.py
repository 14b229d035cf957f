"""Built-in cases: pack a domain, or run a solver on a packing, with the knobs as keywords.

A case is any callable ``case(seed=..., **knobs)`` (see :func:`porosim.study.sweep`). These
are dataclasses: picklable for Dask workers, and their fields identify them in resume keys.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import Any, Mapping

import numpy as np

import porosim
from ..errors import ParameterError

#: outputs a :class:`PackerCase` computes, besides numeric keys of ``packing.info``
PACKER_OUTPUTS = {"volume_fraction": "solid volume fraction", "spheres": "number of spheres",
                  "ks_distance": "Kolmogorov-Smirnov distance of the packed radii from the law",
                  "coordination": "mean coordination number",
                  "overlap": "largest overlap depth over the mean diameter"}


def _named(spec: Any, make: Any, what: str) -> Any:
    """``make(spec)``, or ``make(name, **keywords)`` for a table ``{"name": ..., **keywords}``."""
    if not isinstance(spec, Mapping):
        return make(spec)
    table = dict(spec)
    if "name" not in table:
        raise ParameterError(f"{what}={table!r} is invalid: a table needs a 'name', e.g. {{'name': 'box', ...}}")
    return make(table.pop("name"), **table)


def _grid(knobs: Mapping[str, list]):
    return (dict(zip(knobs, combo)) for combo in itertools.product(*knobs.values()))


@dataclasses.dataclass
class PackerCase:
    """Pack ``domain`` with ``radii`` by ``porosim.packer(packer, **params, **knobs)``.

    ``domain`` and ``radii`` are objects or tables (``{"name": "box", "lengths": [...]}``);
    ``outputs`` are names of :data:`PACKER_OUTPUTS` or numeric keys of ``packing.info``
    (all dimensionless). The wall time is the packer's, ``packing.info["wall_time"]`` (s).

    >>> case = PackerCase("rsa", {"name": "box", "lengths": [2e-4] * 3},
    ...                   {"name": "uniform", "low": 2e-5, "high": 3e-5}, outputs=("volume_fraction",))
    >>> out = case(seed=1, volume_fraction=0.1)
    >>> round(out["volume_fraction"][0], 1), sorted(out)
    (0.1, ['volume_fraction', 'wall_time'])
    """

    packer: Any
    domain: Any
    radii: Any
    params: Mapping = dataclasses.field(default_factory=dict)
    outputs: tuple = ("volume_fraction", "ks_distance", "spheres")

    def check(self, knobs: Mapping[str, list]) -> None:
        """Build the domain, the law and the packer of every setting (bad values raise)."""
        _named(self.domain, porosim.domain, "domain"), _named(self.radii, porosim.distribution, "radii")
        for point in _grid(knobs):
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
    if name == "volume_fraction":
        return float(p.volume_fraction)
    if name == "spheres":
        return float(len(p))
    if name == "ks_distance":
        import scipy.stats
        return float(scipy.stats.kstest(p.radii, law.cdf).statistic) if len(p) else np.nan
    if name == "coordination":
        return float(np.mean(p.coordination_numbers())) if len(p) else np.nan
    if name == "overlap":
        depth = p.overlaps()[2]
        return float(depth.max() / (2 * p.radii.mean())) if len(depth) else 0.0
    value = p.info.get(name)
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value)
    numeric = [k for k, v in p.info.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    raise ParameterError(f"output {name!r} is invalid for a packer case: must be one of "
                         f"{', '.join(PACKER_OUTPUTS)} or a numeric key of packing.info ({', '.join(numeric)})")


@dataclasses.dataclass
class SolverCase:
    """Run ``porosim.solver(solver, **params, **knobs)`` for ``effects`` on ``packing``.

    ``packing`` is a :class:`~porosim.Packing`, a file (read for every case) or a
    :class:`PackerCase`, packed with the case's seed; knobs named ``packing.<param>`` set its
    packer's parameters. ``outputs`` name 0-d variables (with their units) or numeric
    attributes of the solver's Dataset (default: every 0-d numeric variable). The wall time
    is the solver's, ``attrs["wall_time"]`` (s), without reading or packing.

    >>> one = porosim.Packing([[5e-5] * 3], [2e-5], porosim.domain("box", lengths=[1e-4] * 3))
    >>> case = SolverCase("lbm", one, outputs=("porosity",))
    >>> case.check({"resolution": [8, 16]})    # builds each solver: bad values raise here
    """

    solver: Any
    packing: Any
    params: Mapping = dataclasses.field(default_factory=dict)
    effects: Any = None
    outputs: tuple | None = None

    @staticmethod
    def _split(knobs: Mapping) -> tuple[dict, dict]:
        own = {k: v for k, v in knobs.items() if not k.startswith("packing.")}
        return own, {k[len("packing."):]: v for k, v in knobs.items() if k.startswith("packing.")}

    def check(self, knobs: Mapping[str, list]) -> None:
        """Build the solver of every setting and check the effects (bad values raise)."""
        for point in _grid(knobs):
            own, packing = self._split(point)
            porosim.solver(self.solver, **{**self.params, **own}).check_effects(self.effects)
            if packing and not isinstance(self.packing, PackerCase):
                raise ParameterError(f"knobs {sorted('packing.' + k for k in packing)} are invalid: they need "
                                     f"packing=PackerCase(...), not {self.packing!r}")
            if packing:
                self.packing.check({k: [v] for k, v in packing.items()})

    def __call__(self, seed: int = 0, **knobs: Any) -> dict:
        own, packing_knobs = self._split(knobs)
        if isinstance(self.packing, PackerCase):
            packing = self.packing.pack(seed, **packing_knobs)[0]
        else:
            packing = self.packing if isinstance(self.packing, porosim.Packing) else porosim.Packing.read(self.packing)
        ds = porosim.solver(self.solver, **{**self.params, **own}).run(packing, self.effects)
        names = self.outputs or [n for n, v in ds.data_vars.items() if v.ndim == 0 and v.dtype.kind in "biuf"]
        out: dict[str, Any] = {"wall_time": float(ds.attrs["wall_time"])}
        for n in names:
            if n in ds.data_vars and ds[n].ndim == 0:
                out[n] = (float(ds[n]), ds[n].attrs.get("units", "1"), ds[n].attrs.get("long_name", n))
            elif n in ds.attrs:
                out[n] = float(ds.attrs[n])
            else:
                raise ParameterError(f"output {n!r} is not a 0-d variable or an attribute of the {self.solver!r} "
                                     f"result: it has variables {', '.join(ds.data_vars)}, attributes {', '.join(ds.attrs)}")
        return out


def example_quadrature(n: int, seed: int = 0, rule: str = "stratified", delay: float = 0.0) -> dict:
    """pi = integral of 4 / (1 + x^2) over [0, 1] with ``n`` cells: ``rule="midpoint"`` (error
    ~ n^-2, the seed is ignored) or ``"stratified"`` (one random point per cell, error ~
    n^-1.5). ``delay`` s of sleep make it slow (demonstrations). Its exact answer is pi.

    >>> round(example_quadrature(100, rule="midpoint")["integral"], 8)
    3.14160099
    """
    n = int(n)
    if n < 1:
        raise ParameterError(f"n={n!r} is invalid: must be >= 1")
    if rule == "midpoint":
        x = (np.arange(n) + 0.5) / n
    elif rule == "stratified":
        x = (np.arange(n) + np.random.default_rng(seed).random(n)) / n
    else:
        raise ParameterError(f"rule={rule!r} is invalid: must be 'midpoint' or 'stratified'")
    time.sleep(float(delay))
    return {"integral": float(np.mean(4.0 / (1.0 + x * x)))}
