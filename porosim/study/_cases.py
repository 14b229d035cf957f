"""Knobs, seeds and the cases a study runs: functions, packers and solvers on picklable specs."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import itertools
import json
import math
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError

RESERVED = ("seed", "wall_time", "error", "status", "case_key", "message")


class CaseSpecError(ParameterError):
    """A case asks for an output that does not exist or is not a number: a mistake in the
    study itself, raised at once (never recorded as a failed case)."""

# --- knobs -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Knob:
    """One swept parameter: its values (numbers or strings), units and long name."""

    name: str
    values: tuple
    units: str = "1"
    long_name: str = ""

    @classmethod
    def make(cls, name: Any, spec: Any) -> "Knob":
        if not isinstance(name, str) or not name or name in RESERVED or name.startswith("error_"):
            raise ParameterError(f"knob name {name!r} is invalid: must be a non-empty string other "
                                 f"than {', '.join(RESERVED)} and not starting with 'error_'")
        units, long_name = "1", ""
        if isinstance(spec, Knob):
            units, long_name, spec = spec.units, spec.long_name, spec.values
        elif isinstance(spec, Mapping):
            extra = set(spec) - {"values", "units", "long_name"}
            if "values" not in spec or extra:
                raise ParameterError(f"knobs[{name!r}]={dict(spec)!r} is invalid: a table needs "
                                     "'values' and may have 'units' and 'long_name' only")
            units, long_name, spec = str(spec.get("units", "1")), str(spec.get("long_name", "")), spec["values"]
        if isinstance(spec, np.ndarray):
            spec = spec.tolist()
        if isinstance(spec, (str, bytes)) or not isinstance(spec, (list, tuple, range)):
            raise ParameterError(f"knobs[{name!r}]={spec!r} is invalid: must be a list of values "
                                 "(numbers or strings), e.g. [16, 24, 32]")
        values = [v.item() if isinstance(v, np.generic) else v for v in spec]
        if not values:
            raise ParameterError(f"knobs[{name!r}]=[] is invalid: give at least one value")
        if all(isinstance(v, str) for v in values):
            pass
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            if not all(math.isfinite(v) for v in values):
                raise ParameterError(f"knobs[{name!r}]={values!r} is invalid: values must be finite")
            if any(isinstance(v, float) for v in values):
                values = [float(v) for v in values]
        else:
            raise ParameterError(f"knobs[{name!r}]={values!r} is invalid: values must be all numbers "
                                 "or all strings (write booleans as strings or 0/1)")
        if len(set(values)) != len(values):
            raise ParameterError(f"knobs[{name!r}]={values!r} is invalid: values must be distinct")
        return cls(name, tuple(values), units, long_name or name.replace("_", " "))

    @property
    def numeric(self) -> bool:
        return not isinstance(self.values[0], str)


def _knobs(knobs: Any) -> tuple[Knob, ...]:
    if isinstance(knobs, (list, tuple)) and all(isinstance(k, Knob) for k in knobs):
        knobs = {k.name: k for k in knobs}
    if not isinstance(knobs, Mapping) or not knobs:
        raise ParameterError(f"knobs={knobs!r} is invalid: must be a non-empty dict "
                             "{name: [values...]}, e.g. {'resolution': [16, 24, 32]}")
    return tuple(Knob.make(name, spec) for name, spec in knobs.items())


def _seeds(seeds: Any) -> tuple[int, ...]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ParameterError(f"seeds={seeds!r} is invalid: an integer means range(seeds), must be >= 1")
        return tuple(range(int(seeds)))
    if isinstance(seeds, np.ndarray):
        seeds = seeds.tolist()
    if not isinstance(seeds, (list, tuple, range)) or not seeds:
        raise ParameterError(f"seeds={seeds!r} is invalid: must be a non-empty list of integers or a count")
    out = []
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ParameterError(f"seeds={list(seeds)!r} is invalid: seeds must be integers >= 0")
        out.append(int(s))
    if len(set(out)) != len(out):
        raise ParameterError(f"seeds={out!r} is invalid: seeds must be distinct")
    return tuple(out)


# --- cases -----------------------------------------------------------------------------
def plain(obj: Any) -> Any:
    """A JSON-ready description of a spec (objects by ``as_dict()``, functions by name):
    what case keys are made from and what a study file records."""
    if isinstance(obj, Mapping):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if hasattr(obj, "as_dict"):
        return plain(obj.as_dict())
    if isinstance(obj, Path):
        return str(obj)
    if callable(obj):
        return _ref_of(obj)
    return repr(obj)


def _ref_of(func: Callable) -> str:
    return f"{getattr(func, '__module__', '?')}:{getattr(func, '__qualname__', repr(func))}"


@dataclasses.dataclass
class FunctionCase:
    """A case computed by ``function(seed=..., **params, **knobs)`` (knobs override params),
    which returns a dict of floats (or one float, stored as ``value``); a ``wall_time`` key,
    if returned, replaces the measured time (to leave out set-up that no knob changes).
    ``function`` may be a ``"module:attr"`` string (imported where the case runs); it must
    be importable by Dask workers (top level of a module or script). ``units`` and
    ``long_names`` describe the outputs (CF attributes; units default to "1")."""

    function: Any
    params: dict = dataclasses.field(default_factory=dict)
    units: dict = dataclasses.field(default_factory=dict)
    long_names: dict = dataclasses.field(default_factory=dict)

    def _callable(self) -> Callable:
        if isinstance(self.function, str):
            module, _, attr = self.function.partition(":")
            try:
                obj = importlib.import_module(module)
                for part in attr.split("."):
                    obj = getattr(obj, part)
            except (ImportError, AttributeError) as exc:
                raise ParameterError(f"function={self.function!r} is invalid: cannot import it ({exc})") from exc
            return obj
        return self.function

    def describe(self) -> dict:
        f = self.function if isinstance(self.function, str) else _ref_of(self.function)
        return {"kind": "function", "function": f, "params": self.params}

    def check(self, knobs: Sequence[Knob]) -> None:
        func = self._callable()
        if not callable(func):
            raise ParameterError(f"function={self.function!r} is invalid: not callable")
        names = ["seed", *self.params, *(k.name for k in knobs)]
        try:
            sig = inspect.signature(func)
        except (TypeError, ValueError):
            return
        if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
            return
        names = list(dict.fromkeys(names))
        accepted = {k for k, p in sig.parameters.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
        missing = [n for n in names if n not in accepted]
        if missing:
            raise ParameterError(f"function {_ref_of(func)} takes no keyword(s) {', '.join(map(repr, missing))}; "
                                 f"a study calls it as f(seed=..., **knobs); its parameters are: "
                                 f"{', '.join(sig.parameters) or '(none)'}")
        unset = [k for k, p in sig.parameters.items() if p.default is p.empty and k not in names
                 and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        if unset:
            raise ParameterError(f"function {_ref_of(func)} needs {', '.join(map(repr, unset))}: make "
                                 "them knobs, give them in params, or give them defaults")

    def evaluate(self, knobs: dict, seed: int):
        start = time.perf_counter()
        result = self._callable()(seed=seed, **{**self.params, **knobs})
        wall = time.perf_counter() - start
        if not isinstance(result, Mapping):
            result = {"value": result}
        result = dict(result)
        wall = float(result.pop("wall_time", wall))
        meta = {k: (self.units.get(k, "1"), self.long_names.get(k, k.replace("_", " "))) for k in result}
        return result, wall, meta

    def default_target(self) -> str | None:
        return None


def _law(radii: Any):
    from ..config import build_radii
    from ..registry import distribution
    if isinstance(radii, Mapping):
        return build_radii(dict(radii))
    return distribution(radii)


def _domain(domain: Any):
    from ..config import _named
    from ..domains import Domain
    from ..registry import domain as make_domain
    if isinstance(domain, Domain):
        return domain
    if isinstance(domain, Mapping):
        name, params = _named(dict(domain), "domain")
        return make_domain(name, **params)
    raise ParameterError(f"domain={domain!r} is invalid: must be a porosim Domain or a table "
                         "{'name': 'box', 'lengths': [...]}")


def _split(knobs: dict, prefixes: Sequence[str]) -> tuple[dict, dict[str, dict]]:
    """Knobs without a dotted prefix, and those with one, by prefix."""
    own, other = {}, {p: {} for p in prefixes}
    for k, v in knobs.items():
        head, dot, tail = k.partition(".")
        if dot and head in other:
            other[head][tail] = v
        else:
            own[k] = v
    return own, other


def _override(spec: Any, values: dict, what: str) -> Any:
    if not values:
        return spec
    if not isinstance(spec, Mapping):
        raise ParameterError(f"knobs {sorted(f'{what}.{k}' for k in values)} need {what} given as a table "
                             f"(dict of name and keywords), not {spec!r}")
    return {**spec, **values}


PACKER_OUTPUTS = {
    "volume_fraction": ("1", "solid volume fraction"),
    "spheres": ("1", "number of spheres"),
    "ks_distance": ("1", "Kolmogorov-Smirnov distance of packed radii from the law"),
    "coordination": ("1", "mean coordination number"),
    "overlap": ("1", "largest overlap depth over mean diameter"),
}


@dataclasses.dataclass
class PackerCase:
    """A case that packs ``domain`` with ``radii`` by ``packer(**params, **knobs)``.

    Knobs name packer parameters; ``domain.<key>`` and ``radii.<key>`` knobs override keys
    of ``domain`` / ``radii`` given as tables (``{"name": "box", "lengths": [...]}``).
    ``outputs`` are names of :data:`PACKER_OUTPUTS` or numeric keys of ``packing.info``.
    """

    packer: Any
    domain: Any
    radii: Any
    params: dict = dataclasses.field(default_factory=dict)
    outputs: tuple = ("volume_fraction", "ks_distance", "spheres")

    def describe(self) -> dict:
        packer = self.packer if isinstance(self.packer, str) else _ref_of(self.packer)
        return {"kind": "packer", "packer": packer, "params": self.params, "domain": self.domain,
                "radii": self.radii, "outputs": list(self.outputs)}

    def _build(self, knobs: dict):
        from ..registry import packer
        own, other = _split(knobs, ("domain", "radii"))
        pk = packer(self.packer, **{**self.params, **own})
        return (pk, _domain(_override(self.domain, other["domain"], "domain")),
                _law(_override(self.radii, other["radii"], "radii")))

    def check(self, knobs: Sequence[Knob]) -> None:
        for combo in itertools.product(*(k.values for k in knobs)):
            self._build(dict(zip((k.name for k in knobs), combo)))

    def pack(self, knobs: dict, seed: int):
        pk, dom, law = self._build(knobs)
        return pk.pack(dom, law, seed=seed), law

    def evaluate(self, knobs: dict, seed: int):
        packing, law = self.pack(knobs, seed)
        out, meta = {}, {}
        for name in self.outputs:
            out[name] = _packing_metric(packing, law, name)
            meta[name] = PACKER_OUTPUTS.get(name, ("1", name.replace("_", " ")))
        return out, float(packing.info.get("wall_time", math.nan)), meta

    def default_target(self) -> str | None:
        return self.outputs[0] if self.outputs else None


def _packing_metric(p, law, name: str) -> float:
    if name == "volume_fraction":
        return float(p.volume_fraction)
    if name == "spheres":
        return float(len(p))
    if name == "ks_distance":
        import scipy.stats
        return float(scipy.stats.kstest(p.radii, law.cdf).statistic) if len(p) else math.nan
    if name == "coordination":
        return float(np.mean(p.coordination_numbers())) if len(p) else math.nan
    if name == "overlap":
        _, _, depth = p.overlaps()
        return float(depth.max() / (2 * p.radii.mean())) if len(depth) else 0.0
    value = p.info.get(name)
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value)
    raise CaseSpecError(f"output {name!r} is invalid for a packer case: must be one of "
                         f"{', '.join(PACKER_OUTPUTS)} or a numeric key of packing.info "
                         f"({', '.join(k for k, v in p.info.items() if isinstance(v, (int, float)))})")


_PACKINGS: OrderedDict = OrderedDict()  # per-process cache of packings of solver cases


@dataclasses.dataclass
class SolverCase:
    """A case that runs ``solver(**params, **knobs)`` for ``effects`` on a packing.

    ``packing`` is a file path, a :class:`~porosim.Packing`, a :class:`PackerCase` (packed
    with the case's seed; knobs ``packing.<param>`` set its parameters) or a scene-style
    table (``{"file": ...}`` or packer/domain/radii/params). ``outputs`` name scalar
    variables or attributes of the solver's Dataset (default: every scalar variable).
    The wall time is the solver's, without the packing. On Dask a Packing object travels
    with every case: give a large bed as a file (workers read it once and keep the last
    few packings they used).
    """

    solver: Any
    packing: Any
    params: dict = dataclasses.field(default_factory=dict)
    effects: Any = None
    outputs: tuple | None = None

    def __post_init__(self) -> None:
        if isinstance(self.packing, Mapping) and "file" not in self.packing:
            t = dict(self.packing)
            if "packer" not in t or "radii" not in t:
                raise ParameterError(f"packing={t!r} is invalid: a table needs file = ..., or packer, "
                                     "radii and domain")
            self.packing = PackerCase(t["packer"], t.get("domain", {"name": "box"}), t["radii"],
                                      dict(t.get("params", {})))
        elif isinstance(self.packing, Mapping):
            self.packing = str(self.packing["file"])
        elif isinstance(self.packing, Path):
            self.packing = str(self.packing)

    def describe(self) -> dict:
        from ..packing import Packing
        solver = self.solver if isinstance(self.solver, str) else _ref_of(self.solver)
        if isinstance(self.packing, PackerCase):
            packing = self.packing.describe()
        elif isinstance(self.packing, Packing):
            packing = {"spheres": len(self.packing), "sha1": hashlib.sha1(
                self.packing.positions.tobytes() + self.packing.radii.tobytes()).hexdigest()}
        else:
            packing = str(self.packing)
        return {"kind": "solver", "solver": solver, "params": self.params, "effects": self.effects,
                "packing": packing, "outputs": None if self.outputs is None else list(self.outputs)}

    def _solver(self, knobs: dict):
        from ..registry import solver
        return solver(self.solver, **{**self.params, **knobs})

    def check(self, knobs: Sequence[Knob]) -> None:
        names = [k.name for k in knobs]
        for combo in itertools.product(*(k.values for k in knobs)):
            own, other = _split(dict(zip(names, combo)), ("packing",))
            self._solver(own).check_effects(self.effects)
            if other["packing"]:
                if not isinstance(self.packing, PackerCase):
                    raise ParameterError(f"knobs packing.* need packing given as a PackerCase or a "
                                         f"packer table, not {self.packing!r}")
                self.packing._build(other["packing"])

    def _packing(self, knobs: dict, seed: int):
        from ..packing import Packing
        if isinstance(self.packing, Packing):
            return self.packing
        key = json.dumps(plain([self.describe()["packing"], knobs, seed]), sort_keys=True)
        if key not in _PACKINGS:
            if isinstance(self.packing, PackerCase):
                _PACKINGS[key] = self.packing.pack(knobs, seed)[0]
            else:
                _PACKINGS[key] = Packing.read(self.packing)
            while len(_PACKINGS) > 4:
                _PACKINGS.popitem(last=False)
        return _PACKINGS[key]

    def evaluate(self, knobs: dict, seed: int):
        own, other = _split(knobs, ("packing",))
        packing = self._packing(other["packing"], seed)
        solver = self._solver(own)
        start = time.perf_counter()
        ds = solver.run(packing, self.effects)
        wall = float(ds.attrs.get("wall_time", time.perf_counter() - start))
        names = self.outputs or [n for n, v in ds.data_vars.items() if v.ndim == 0 and v.dtype.kind in "biuf"]
        out, meta = {}, {}
        for name in names:
            if name in ds.data_vars:
                if ds[name].ndim:
                    raise CaseSpecError(f"output {name!r} of the {solver.name!r} result has dims "
                                        f"{ds[name].dims}, not a scalar: reduce it in a FunctionCase")
                out[name] = float(ds[name])
                meta[name] = (ds[name].attrs.get("units", "1"), ds[name].attrs.get("long_name", name))
            elif name in ds.attrs:
                out[name] = float(ds.attrs[name])
                meta[name] = ("1", name.replace("_", " "))
            else:
                raise CaseSpecError(f"output {name!r} is not in the {solver.name!r} result: it has "
                                     f"variables {', '.join(ds.data_vars)} and attributes {', '.join(ds.attrs)}")
        return out, wall, meta

    def default_target(self) -> str | None:
        return self.outputs[0] if self.outputs else None


def make_case(spec: Any):
    """A case from a callable, a ``"module:attr"`` string, a case object or a table with
    one of the keys ``function``, ``packer`` or ``solver`` (the ``[case]`` of a study file)."""
    if isinstance(spec, (FunctionCase, PackerCase, SolverCase)):
        return spec
    if isinstance(spec, str):
        if ":" not in spec:
            raise ParameterError(f"case={spec!r} is invalid: a string names a function as 'module:attr'; "
                                 "for a packer or solver give a PackerCase/SolverCase or a table")
        return FunctionCase(spec)
    if callable(spec):
        return FunctionCase(spec)
    if isinstance(spec, Mapping):
        t = dict(spec)
        kinds = [k for k in ("function", "packer", "solver") if k in t]
        if len(kinds) != 1:
            raise ParameterError(f"case={t!r} is invalid: needs exactly one of 'function', 'packer', 'solver'")
        kind = kinds[0]
        allowed = {"function": {"function", "params", "units", "long_names"},
                   "packer": {"packer", "params", "domain", "radii", "outputs"},
                   "solver": {"solver", "params", "packing", "effects", "outputs"}}[kind]
        extra = set(t) - allowed
        if extra:
            raise ParameterError(f"case table has unknown key(s) {sorted(extra)}; a {kind} case takes "
                                 f"{', '.join(sorted(allowed))}")
        if kind == "function":
            return FunctionCase(t["function"], dict(t.get("params", {})), dict(t.get("units", {})),
                                dict(t.get("long_names", {})))
        if kind == "packer":
            if "domain" not in t or "radii" not in t:
                raise ParameterError("a packer case needs 'domain' and 'radii'")
            return PackerCase(t["packer"], t["domain"], t["radii"], dict(t.get("params", {})),
                              tuple(t.get("outputs", PackerCase.outputs)))
        if "packing" not in t:
            raise ParameterError("a solver case needs 'packing' (a file or a packer table)")
        outputs = t.get("outputs")
        return SolverCase(t["solver"], t["packing"], dict(t.get("params", {})), t.get("effects"),
                          None if outputs is None else tuple(outputs))
    raise ParameterError(f"case={spec!r} is invalid: must be a function, a 'module:attr' string, "
                         "a FunctionCase/PackerCase/SolverCase or a table")


def _execute(case, knobs: dict, seed: int, raise_errors: bool, repeat: int = 1) -> dict:
    """Run one case (on whichever worker); a failure of the run is returned as a record.

    A ``ParameterError`` raised by the run (e.g. an explicit time step above a solver's
    stability limit) is a failure of that setting and is recorded too; set-up mistakes
    are caught before anything runs (:meth:`Study.__init__` builds every packer/solver).
    With ``repeat`` > 1 the case runs that many times: the outputs are the first run's and
    the wall time the shortest (the least disturbed by other jobs, as ``timeit`` does)."""
    start = time.perf_counter()
    try:
        outputs, wall, meta = case.evaluate(dict(knobs), seed)
        for _ in range(repeat - 1):
            wall = min(wall, case.evaluate(dict(knobs), seed)[1])
        clean = {}
        for name, value in outputs.items():
            if not isinstance(name, str) or not name or name in RESERVED or name.startswith("error"):
                raise CaseSpecError(f"output name {name!r} is invalid: must be a string other than "
                                     f"{', '.join(RESERVED)} and not starting with 'error'")
            try:
                clean[name] = float(value)
            except (TypeError, ValueError):
                raise CaseSpecError(f"output {name!r}={value!r} is invalid: a study output must be a number") from None
    except CaseSpecError:
        raise
    except Exception as exc:  # the run failed (including a ParameterError of one knob value)
        if raise_errors:
            raise
        return {"status": -1, "outputs": {}, "meta": {}, "wall_time": time.perf_counter() - start,
                "message": f"{type(exc).__name__}: {exc}"}
    return {"status": 1, "outputs": clean, "meta": meta, "wall_time": float(wall), "message": ""}


# --- the example case ------------------------------------------------------------------
def example_quadrature(n: int, seed: int = 0, rule: str = "stratified", delay: float = 0.0) -> dict:
    """π = ∫₀¹ 4 / (1 + x²) dx estimated with ``n`` cells: ``rule="midpoint"`` (error ∝ n⁻²,
    the seed is ignored) or ``"stratified"`` (one random point per cell; error ∝ n⁻¹·⁵).
    ``delay`` seconds of sleep make the case artificially slow (for demonstrations).
    A cheap case for trying out studies; its exact answer is ``math.pi``."""
    n = int(n)
    if n < 1:
        raise ParameterError(f"n={n!r} is invalid: must be >= 1")
    if rule == "midpoint":
        x = (np.arange(n) + 0.5) / n
    elif rule == "stratified":
        x = (np.arange(n) + np.random.default_rng(seed).random(n)) / n
    else:
        raise ParameterError(f"rule={rule!r} is invalid: must be 'midpoint' or 'stratified'")
    if delay:
        time.sleep(float(delay))
    return {"integral": float(np.mean(4.0 / (1.0 + x * x)))}

