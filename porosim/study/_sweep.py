"""`sweep`: one case at every knob setting and seed, gathered in one xarray.Dataset."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import itertools
import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import xarray as xr

import porosim
from ..errors import FileFormatError, ParameterError
from ..validate import check_choice, check_int, check_positive

log = logging.getLogger("porosim.study")
RESERVED = ("seed", "wall_time", "error", "status", "case_key", "message")


def sweep(case: Callable, knobs: Mapping, *, seeds: Any = (0,), reference: Any = None, target: str | None = None,
          error: str = "relative", target_error: float = 0.01, client: Any = None, workers: int | None = None,
          path: Any = None, resume: bool = True, retry_failed: bool = False, errors: str = "record",
          warmup: bool = False, repeat: int = 1, progress: bool = False, title: str = "") -> xr.Dataset:
    """Run ``case(seed=s, **setting)`` at every setting of the knob grid and every seed.

    case : callable returning a float (output ``value``) or a dict ``{name: value}`` of floats,
        ``(float, units)`` or ``(float, units, long_name)``; a ``wall_time`` key (s) replaces
        the measured time. :class:`PackerCase` and :class:`SolverCase` are cases.
    knobs : ``{name: [values]}`` or ``{name: {"values": [...], "units": "s", "long_name": ...}}``,
        all numbers or all strings; the first knob labels a curve's points, each setting of the
        others is a curve. seeds : repeats of each setting (an int n means ``range(n)``).
    reference : what ``target`` (default: the first output) is compared with: a value; a
        function of the knobs (and of ``seed`` if it takes it); a dict ``{knob: value}`` naming
        the finest setting, whose run with the same seed and the same other knobs is the
        reference; a DataArray; None (no ``error``: a parameter study).
    error : "relative" or "absolute"; target_error : what :func:`summary` asks for (0.01 = 1 %).
    client : None runs the cases here; "local" (a new LocalCluster of ``workers`` processes),
        a ``distributed.Client``, a cluster object or an address "tcp://host:8786": on Dask.
    path : netCDF file written after each case; with ``resume`` its finished and failed
        cases are reused (failed ones rerun with ``retry_failed``). A case is known by a key
        of the case, its knob values, its seed and the porosim version.
    errors : "record": a case that raises any exception - a ``ParameterError`` too, e.g. a time
        step the solver refuses - is recorded (``status`` -1, ``message``) and logged to the
        ``porosim.study`` logger, and the sweep goes on; "raise" re-raises it. Mistakes in the
        sweep itself (bad knobs, outputs that are not numbers, a target the case does not
        return) raise ``ParameterError`` whatever ``errors`` says.
    warmup : run the first pending case once, unrecorded (imports, JIT compilation).
    repeat : run each case this many times: the first run's outputs, the shortest wall time.

    Returns a Dataset of dims ``(*knobs, "seed")``: every output, ``wall_time`` (s), ``error``,
    ``status`` (1 finished, -1 failed, 0 not run), ``case_key`` and ``message``.

    >>> import math
    >>> from porosim.study import example_quadrature
    >>> ds = sweep(example_quadrature, {"n": [10, 100], "rule": ["midpoint", "stratified"]},
    ...            seeds=2, reference=math.pi)
    >>> err = ds["error"].sel(rule="midpoint")
    >>> dict(ds["error"].sizes), bool((err.sel(n=100) < err.sel(n=10)).all())
    ({'n': 2, 'rule': 2, 'seed': 2}, True)
    """
    knobs, seeds = _knobs(knobs), _seeds(seeds)
    check_choice("error", error, ("relative", "absolute")), check_choice("errors", errors, ("record", "raise"))
    target_error, repeat = check_positive("target_error", target_error), check_int("repeat", repeat, minimum=1)
    reference = _reference(reference, knobs, error)
    _check_case(case, knobs)
    path = None if path is None else Path(path)
    description = json.dumps(plain(case, strict=path is not None), sort_keys=True)
    ds = _empty(knobs, seeds, {"title": title or "porosim study", "porosim_study": description,
                               "knobs": ",".join(knobs), "target_error": target_error})
    cases = {}  # key: (index, setting, seed), seed by seed
    for s_i, seed in enumerate(seeds):
        for idx in itertools.product(*(range(len(v)) for v, _ in knobs.values())):
            point = {n: knobs[n][0][i] for n, i in zip(knobs, idx)}
            key = ds["case_key"].values[idx + (s_i,)] = case_key(description, point, seed)
            cases[key] = (idx + (s_i,), point, seed)
    if path is not None and resume and path.exists():
        _reuse(ds, path, cases, retry_failed, knobs)
    ds.attrs["cases_reused"] = int((ds["status"] != 0).sum())

    def result() -> xr.Dataset:
        status, out = ds["status"].values, ds.copy()
        out.attrs.update(cases_finished=int((status == 1).sum()), cases_failed=int((status == -1).sum()))
        return out if reference is None else _add_error(out, reference, target, error, knobs)

    def done(key: str, point: Mapping, seed: int, rec: dict) -> None:
        """Record a finished case once (Dask may run one twice), save, check the target."""
        if ds["status"].values[cases[key][0]] != 0:
            return
        _put(ds, cases[key][0], rec, knobs)
        bar.update(1)
        if rec["status"] == -1:
            setting = ", ".join(f"{k}={v!r}" for k, v in point.items())
            log.warning("porosim.study: case %s, seed=%d failed: %s", setting, seed, rec["message"])
        if path is not None:
            porosim.write_result(result(), path)
        if rec["status"] == 1 and reference is not None and target is not None and target not in rec["outputs"]:
            raise ParameterError(f"target={target!r} is invalid: the case's outputs are {sorted(rec['outputs'])}")

    from tqdm.auto import tqdm
    pending = [(i, p, s, k) for k, (i, p, s) in cases.items() if ds["status"].values[i] == 0]
    with tqdm(total=len(cases), initial=len(cases) - len(pending), disable=not progress, desc=title or "sweep",
              unit="case") as bar:
        if pending and client is None:
            if warmup:
                _execute(case, pending[0][1], pending[0][2], False)
            for _, point, seed, key in pending:
                done(key, point, seed, _execute(case, point, seed, errors == "raise", repeat))
        elif pending:
            from ._dask import run
            run(case, pending, client, workers, errors == "raise", repeat, warmup, done,
                execute=_execute, failed=failed)
    return result()


# --- knobs, seeds, reference, case ---------------------------------------------------------------
def _knobs(knobs: Any) -> dict[str, tuple[tuple, dict]]:
    """``{name: (values, CF attributes)}``, checked."""
    if not isinstance(knobs, Mapping) or not knobs:
        raise ParameterError(f"knobs={knobs!r} is invalid: must be a non-empty dict {{name: [values...]}}")
    out = {}
    for name, spec in knobs.items():
        if not isinstance(name, str) or not name or name in RESERVED or name.startswith("error"):
            raise ParameterError(f"knob name {name!r} is invalid: must be a string other than {', '.join(RESERVED)}, "
                                 "not starting with 'error'")
        table = spec if isinstance(spec, Mapping) and not set(spec) - {"values", "units", "long_name"} else {"values": spec}
        given = table.get("values")
        values = [v.item() if isinstance(v, np.generic) else v for v in given] if isinstance(
            given, (list, tuple, range, np.ndarray)) else []
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
        if not values or len(set(values)) < len(values) or not (numbers or all(isinstance(v, str) for v in values)):
            raise ParameterError(f"knobs[{name!r}]={spec!r} is invalid: must be a non-empty list of distinct values, "
                                 "all finite numbers or all strings, e.g. [16, 24, 32], or a table with 'values' "
                                 "and optionally 'units' and 'long_name'")
        attrs = {"units": "1", "long_name": name.replace("_", " "), **{k: str(v) for k, v in table.items() if k != "values"}}
        out[name] = (tuple(map(float, values)) if numbers and any(isinstance(v, float) for v in values) else tuple(values),
                     attrs)
    return out


def _seeds(given: Any) -> tuple[int, ...]:
    seeds = range(int(given)) if isinstance(given, (int, np.integer)) and not isinstance(given, bool) else given
    if not isinstance(seeds, (list, tuple, range)) or not seeds or len(set(seeds)) < len(seeds) or not all(
            isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ParameterError(f"seeds={given!r} is invalid: must be a count >= 1 or a list of distinct integers >= 0")
    return tuple(int(s) for s in seeds)


def _reference(ref: Any, knobs: Mapping, error: str) -> Any:
    if isinstance(ref, Mapping) and ref and all(k in knobs and v in knobs[k][0] for k, v in ref.items()):
        return dict(ref)
    if ref is None or callable(ref) or isinstance(ref, xr.DataArray):
        return ref
    if isinstance(ref, (int, float, np.number)) and not isinstance(ref, bool) and math.isfinite(ref) and (
            ref != 0 or error == "absolute"):
        return float(ref)
    raise ParameterError(f"reference={ref!r} is invalid: must be None, a finite number (not 0 with error='relative': "
                         "use error='absolute'), a function of the knobs, an xarray.DataArray, or a dict {knob: value} "
                         f"naming the finest setting among {({n: list(v) for n, (v, _) in knobs.items()})}")


def _check_case(case: Any, knobs: Mapping) -> None:
    """The case takes ``seed`` and every knob as keywords, and its own ``check`` (if any)
    builds what each setting needs: bad values raise before anything runs."""
    if not callable(case):
        raise ParameterError(f"case={case!r} is invalid: must be a callable case(seed=..., **knobs), e.g. a PackerCase")
    try:
        inspect.signature(case).bind(seed=0, **{n: v[0] for n, (v, _) in knobs.items()})
    except TypeError as exc:
        raise ParameterError(f"case {plain(case)} is invalid for knobs {list(knobs)}: a sweep calls case(seed=..., "
                             f"**knobs), and {exc} (bind fixed ones with functools.partial)") from None
    except ValueError:  # no signature to check
        pass
    if hasattr(case, "check"):
        case.check({n: list(v) for n, (v, _) in knobs.items()})


# --- case keys ----------------------------------------------------------------------------------
def plain(obj: Any, strict: bool = False) -> Any:
    """A JSON-ready description of a case (objects by ``as_dict()`` or their dataclass
    fields, functions by ``module:qualname``), from which case keys are made. ``strict``
    (resuming from a file): a lambda, a local function or an object whose ``repr`` is its
    address cannot be told apart from another one of its kind, and raises ParameterError.

    >>> import functools, math
    >>> plain(functools.partial(math.hypot, 3.0))
    {'partial': 'math:hypot', 'args': [3.0], 'keywords': {}}
    """
    if isinstance(obj, Mapping):
        return {str(k): plain(v, strict) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [plain(v, strict) for v in obj]
    if obj is None or isinstance(obj, (bool, int, float, str, np.generic, Path)):
        return obj.item() if isinstance(obj, np.generic) else str(obj) if isinstance(obj, Path) else obj
    if hasattr(obj, "as_dict"):
        return plain(obj.as_dict(), strict)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"@class": type(obj).__qualname__, **{f.name: plain(getattr(obj, f.name), strict)
                                                     for f in dataclasses.fields(obj)}}
    if isinstance(obj, functools.partial):
        return {"partial": plain(obj.func, strict), "args": plain(obj.args, strict), "keywords": plain(obj.keywords, strict)}
    name = getattr(obj, "__qualname__", None)
    text = f"{getattr(obj, '__module__', '?')}:{name}" if name else repr(obj)
    if strict and ("<" in (name or "") or " at 0x" in text):
        raise ParameterError(f"case {text} is invalid with path=: it cannot be told apart from another lambda, local "
                             "function or object of its kind in the results file; define it at the top level of a module")
    return text


def case_key(description: str, point: Mapping, seed: int) -> str:
    """The key of one case: the case's description, knob values, seed and porosim version."""
    text = json.dumps([description, dict(point), seed, porosim.__version__], sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:20]


# --- one case ----------------------------------------------------------------------------------
def _timed(case: Callable, point: Mapping, seed: int) -> tuple[Any, float]:
    """The case's result (without ``wall_time``) and its wall time (s): measured, or the result's."""
    start = time.perf_counter()
    out = case(seed=seed, **point)
    if isinstance(out, Mapping) and "wall_time" in out:
        return {k: v for k, v in out.items() if k != "wall_time"}, float(out["wall_time"])
    return out, time.perf_counter() - start


def failed(exc: BaseException, wall: float) -> dict:
    """The record of a case that raised ``exc``."""
    return {"status": -1, "outputs": {}, "meta": {}, "wall_time": wall, "message": f"{type(exc).__name__}: {exc}"}


def _execute(case: Callable, point: Mapping, seed: int, raise_errors: bool, repeat: int = 1) -> dict:
    """Run one case, here or on a worker: its record. An exception of the case (any, a
    ParameterError too) is recorded unless ``raise_errors``; an output that is not a
    number raises ParameterError (a mistake in the sweep)."""
    start = time.perf_counter()
    try:
        first, wall = _timed(case, point, seed)
        for _ in range(repeat - 1):
            wall = min(wall, _timed(case, point, seed)[1])
    except Exception as exc:
        if raise_errors:
            raise
        return failed(exc, time.perf_counter() - start)
    values, meta = {}, {}
    for name, value in (first if isinstance(first, Mapping) else {"value": first}).items():
        parts = value if isinstance(value, tuple) else (value,)
        try:
            if not (isinstance(name, str) and name not in RESERVED and not name.startswith("error") and len(parts) <= 3):
                raise TypeError
            number, units, long_name = parts + (None, "1", name.replace("_", " "))[len(parts):]
            values[name], meta[name] = float(number), (str(units), str(long_name))
        except (TypeError, ValueError):
            raise ParameterError(f"output {name!r}={value!r} is invalid: must be a number, (number, units) or (number, "
                                 f"units, long_name), named other than {', '.join(RESERVED)}, not error...") from None
    return {"status": 1, "outputs": values, "meta": meta, "wall_time": wall, "message": ""}


# --- the Dataset and its file ----------------------------------------------------------------------
def _var(output: str, knobs: Mapping) -> str:
    """An output's variable: its name, or ``<name>_result`` when a knob has that name."""
    return f"{output}_result" if output in knobs else output


def _empty(knobs: Mapping, seeds: tuple, attrs: dict) -> xr.Dataset:
    """The Dataset of a sweep before any case ran (outputs are added by :func:`_put`)."""
    dims, shape = (*knobs, "seed"), (*(len(v) for v, _ in knobs.values()), len(seeds))
    coords = {n: (n, np.array(v), a) for n, (v, a) in knobs.items()}
    coords["seed"] = ("seed", np.array(seeds, dtype=np.int64), {"units": "1", "long_name": "random seed"})
    return xr.Dataset({
        "wall_time": (dims, np.full(shape, np.nan), {"units": "s", "long_name": "wall time of the case"}),
        "status": (dims, np.zeros(shape, np.int8), {"units": "1", "long_name": "case status", "flag_meanings":
                                                    "failed not_run finished", "flag_values": np.int8([-1, 0, 1])}),
        "case_key": (dims, np.full(shape, "", object), {"long_name": "key of the case (case, knobs, seed, version)"}),
        "message": (dims, np.full(shape, "", object), {"long_name": "error message of a failed case"}),
    }, coords=coords, attrs={**attrs, "Conventions": "CF-1.8", "source": f"porosim {porosim.__version__}",
                             "cases": int(np.prod(shape))})


def _put(ds: xr.Dataset, idx: tuple, rec: Mapping, knobs: Mapping) -> None:
    """Write one case's record into ``ds`` at ``idx``."""
    for name, value in rec["outputs"].items():
        if _var(name, knobs) not in ds:
            ds[_var(name, knobs)] = xr.full_like(ds["wall_time"], np.nan).assign_attrs(
                units=rec["meta"][name][0], long_name=rec["meta"][name][1], porosim_study_output=name)
        ds[_var(name, knobs)].values[idx] = value
    for var in ("status", "wall_time", "message"):
        ds[var].values[idx] = rec[var]


def _reuse(ds: xr.Dataset, path: Path, cases: Mapping, retry_failed: bool, knobs: Mapping) -> None:
    """Copy into ``ds`` the cases of the study file ``path`` that it has too: the finished ones,
    and the failed ones unless ``retry_failed``."""
    old = porosim.open_result(path)
    if "porosim_study" not in old.attrs or "case_key" not in old:
        raise FileFormatError(f"{str(path)!r} is a porosim result but not a study file: pass another path")
    outputs = {v.attrs["porosim_study_output"]: v for v in old.data_vars.values() if "porosim_study_output" in v.attrs}
    meta = {o: (v.attrs["units"], v.attrs["long_name"]) for o, v in outputs.items()}
    for idx in zip(*np.nonzero(old["status"].values == 1 if retry_failed else old["status"].values != 0)):
        if str(old["case_key"].values[idx]) in cases:
            rec = {var: f(old[var].values[idx]) for var, f in (("status", int), ("wall_time", float), ("message", str))}
            rec["outputs"] = {o: v.values[idx] for o, v in outputs.items() if not np.isnan(v.values[idx])}
            _put(ds, cases[str(old["case_key"].values[idx])][0], {**rec, "meta": meta}, knobs)


def _add_error(ds: xr.Dataset, ref: Any, target: str | None, kind: str, knobs: Mapping) -> xr.Dataset:
    """``ds`` with the ``error`` of ``target`` (default: the first output) against ``ref``."""
    outputs = [v.attrs["porosim_study_output"] for v in ds.data_vars.values() if "porosim_study_output" in v.attrs]
    target = target or next(iter(outputs), None)
    if target not in outputs:
        return ds
    da, extra, text = ds[_var(target, knobs)], {}, "a DataArray" if isinstance(ref, xr.DataArray) else f"value {ref!r}"
    if callable(ref):
        seed = "seed" in inspect.signature(ref).parameters
        points = itertools.product(*(da[d].values.tolist() for d in da.dims))
        vals = [ref(**{k: v for k, v in zip(da.dims, p) if k != "seed" or seed}) for p in points]
        ref, text = da.copy(data=np.reshape(np.asarray(vals, dtype=float), da.shape)), f"function {plain(ref)}"
    elif isinstance(ref, dict):
        extra = {"reference_case": json.dumps(ref)}
        ref, text = da.sel(ref, drop=True), f"the run at {', '.join(f'{k}={v!r}' for k, v in ref.items())} with the same seed"
    ds["error"] = (abs(da - ref) / (abs(ref) if kind == "relative" else 1.0)).transpose(*da.dims)
    ds["error"].attrs = {"units": "1" if kind == "relative" else da.attrs["units"], "output": target, "reference": text,
                         "long_name": f"{kind} error of {da.attrs['long_name']}", "error_kind": kind, **extra}
    ds.attrs["target"] = target
    return ds
