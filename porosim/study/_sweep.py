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


def sweep(case: Callable, knobs: Mapping, *, seeds: Any = (0,), reference: Any = None,
          target: str | None = None, error: str = "relative", target_error: float = 0.01,
          client: Any = None, workers: int | None = None, path: Any = None, resume: bool = True,
          retry_failed: bool = False, errors: str = "record", warmup: bool = False,
          repeat: int = 1, checkpoint: float = 0.0, progress: bool = False,
          title: str = "") -> xr.Dataset:
    """Run ``case(seed=s, **setting)`` at every setting of the knob grid and every seed.

    case : callable returning a float (the output ``value``) or a dict ``{name: value}`` of
        floats, ``(float, units)`` or ``(float, units, long_name)``; a ``wall_time`` key (s)
        replaces the measured time. :class:`PackerCase` and :class:`SolverCase` are cases.
    knobs : ``{name: [values]}`` or ``{name: {"values": [...], "units": "s", "long_name": ...}}``,
        all numbers or all strings. The first knob labels the points of a curve; each
        combination of the others is a curve.
    seeds : repeats of every setting (an int n means ``range(n)``).
    reference : what ``target`` is compared with: a value; a function of the knobs (and of
        ``seed`` if it takes one); a dict ``{knob: value}`` naming the finest setting, whose
        run with the same seed and the same values of the other knobs is the reference; a
        DataArray over some of the dims; or None (no ``error``: a parameter study).
    target : the output whose error is ``error`` (default: the case's first output).
    error : "relative" or "absolute"; target_error : what :func:`summary` asks for (0.01 = 1 %).
    client : None runs the cases here, one after another; "local" (a new LocalCluster of
        ``workers`` processes, one per core by default), a ``distributed.Client``, a cluster
        object or a scheduler address "tcp://host:8786" run them on Dask.
    path : netCDF file written after each case (at most every ``checkpoint`` s, and at the
        end). With ``resume`` its finished and failed cases are reused, not rerun (failed
        ones are with ``retry_failed``); case keys include the porosim version.
    errors : "record": a case that raises any exception - a ``ParameterError`` too, e.g. a
        time step the solver refuses - is recorded (``status`` -1, its ``message``), logged
        to the ``porosim.study`` logger, and the sweep goes on; "raise" re-raises it.
        Mistakes in the sweep itself (bad knobs, an output that is not a number, a target
        the case does not return) raise ``ParameterError`` whatever ``errors`` says.
    warmup : run the first pending case once, unrecorded (imports, JIT compilation).
    repeat : run each case this many times; the outputs are the first run's, the wall time
        the shortest (the least disturbed, as ``timeit``).

    Returns an ``xarray.Dataset`` of dims ``(*knobs, "seed")``: every output, ``wall_time``
    (s), ``error``, ``status`` (1 finished, -1 failed, 0 not run), ``case_key``, ``message``.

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
    checkpoint, reference = check_positive("checkpoint", checkpoint, allow_zero=True), _reference(reference, knobs, error)
    _check_case(case, knobs)
    path = None if path is None else Path(path)
    description = json.dumps(plain(case, strict=path is not None), sort_keys=True)
    grid = []  # (index, setting, seed, key) of every case, seed by seed
    for s_i, seed in enumerate(seeds):
        for idx in itertools.product(*(range(len(v)) for v, _ in knobs.values())):
            point = {n: knobs[n][0][i] for n, i in zip(knobs, idx)}
            grid.append((idx + (s_i,), point, seed, case_key(description, point, seed)))
    old = _read(path) if path is not None and resume and path.exists() else {}
    records = {g[3]: old[g[3]] for g in grid if g[3] in old and (old[g[3]]["status"] == 1 or not retry_failed)}
    attrs = {"title": title or "porosim study", "porosim_study": description, "target_error": target_error,
             "knobs": ",".join(knobs), "cases_reused": len(records)}

    def dataset() -> xr.Dataset:
        ds = _dataset(records, grid, knobs, seeds, attrs)
        return ds if reference is None else _add_error(ds, reference, target, error, knobs)

    from tqdm.auto import tqdm
    bar = tqdm(total=len(grid), initial=len(records), disable=not progress, desc=title or "sweep", unit="case")
    saved = [-math.inf, len(records)]  # when the file was written, and with how many records

    def done(key: str, point: Mapping, seed: int, rec: dict) -> None:
        """Record a finished case once (Dask may run one twice), save, check the target."""
        if key in records:
            return
        records[key] = rec
        bar.update(1)
        if rec["status"] == -1:
            setting = ", ".join(f"{k}={v!r}" for k, v in point.items())
            log.warning("porosim.study: case %s, seed=%d failed: %s", setting, seed, rec["message"])
        if path is not None and time.monotonic() - saved[0] >= checkpoint:
            saved[:] = time.monotonic(), len(records)
            porosim.write_result(dataset(), path)
        if rec["status"] == 1 and reference is not None and target is not None and target not in rec["outputs"]:
            raise ParameterError(f"target={target!r} is invalid: the case's outputs are {sorted(rec['outputs'])}")

    pending = [g for g in grid if g[3] not in records]
    try:
        if pending and client is None:
            if warmup:
                _execute(case, pending[0][1], pending[0][2], False)
            for _, point, seed, key in pending:
                done(key, point, seed, _execute(case, point, seed, errors == "raise", repeat))
        elif pending:
            from ._dask import run
            run(case, pending, client, workers, errors == "raise", repeat, warmup, done)
    finally:
        bar.close()
        if path is not None and (saved[1] != len(records) or not path.exists()):
            porosim.write_result(dataset(), path)
    return dataset()


# --- knobs, seeds, reference, case ---------------------------------------------------------------
def _knobs(knobs: Any) -> dict[str, tuple[tuple, dict]]:
    """``{name: (values, attrs)}``, checked."""
    if not isinstance(knobs, Mapping) or not knobs:
        raise ParameterError(f"knobs={knobs!r} is invalid: must be a non-empty dict {{name: [values...]}}, "
                             "e.g. {'resolution': [16, 24, 32]}")
    out = {}
    for name, spec in knobs.items():
        if not isinstance(name, str) or not name or name in RESERVED or name.startswith("error"):
            raise ParameterError(f"knob name {name!r} is invalid: must be a non-empty string other than "
                                 f"{', '.join(RESERVED)}, not starting with 'error'")
        attrs = {"units": "1", "long_name": name.replace("_", " ")}
        if isinstance(spec, Mapping) and "values" in spec and not set(spec) - {"values", "units", "long_name"}:
            attrs.update({k: str(v) for k, v in spec.items() if k != "values"})
            spec = spec["values"]
        values = [v.item() if isinstance(v, np.generic) else v for v in spec] \
            if isinstance(spec, (list, tuple, range, np.ndarray)) else []
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
        if not values or len(set(values)) < len(values) or not (numbers or all(isinstance(v, str) for v in values)):
            raise ParameterError(f"knobs[{name!r}]={spec!r} is invalid: must be a non-empty list of distinct values, "
                                 "all finite numbers or all strings, e.g. [16, 24, 32], or a table with 'values' "
                                 "and optionally 'units' and 'long_name'")
        out[name] = (tuple(float(v) for v in values) if numbers and any(isinstance(v, float) for v in values)
                     else tuple(values), attrs)
    return out


def _seeds(given: Any) -> tuple[int, ...]:
    seeds = range(int(given)) if isinstance(given, (int, np.integer)) and not isinstance(given, bool) else given
    if not isinstance(seeds, (list, tuple, range)) or not seeds or len(set(seeds)) < len(seeds) or not all(
            isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ParameterError(f"seeds={given!r} is invalid: must be a count >= 1 or a non-empty list of "
                             "distinct integers >= 0")
    return tuple(int(s) for s in seeds)


def _reference(ref: Any, knobs: Mapping, error: str) -> Any:
    if ref is None or callable(ref) or isinstance(ref, xr.DataArray):
        return ref
    if isinstance(ref, Mapping) and ref:
        bad = {k: v for k, v in ref.items() if k not in knobs or v not in knobs[k][0]}
        if bad:
            raise ParameterError(f"reference={dict(ref)!r} is invalid: a dict names the finest setting by knob "
                                 f"values; {bad} are not among {({n: list(v) for n, (v, _) in knobs.items()})}")
        return {k: knobs[k][0][knobs[k][0].index(v)] for k, v in ref.items()}
    if isinstance(ref, (int, float, np.number)) and not isinstance(ref, bool) and math.isfinite(ref):
        if ref == 0 and error == "relative":
            raise ParameterError("reference=0 is invalid with error='relative': use error='absolute'")
        return float(ref)
    raise ParameterError(f"reference={ref!r} is invalid: must be None, a finite number, a function of the "
                         "knobs, a dict {knob: value} naming the finest setting, or an xarray.DataArray")


def _check_case(case: Any, knobs: Mapping) -> None:
    """The case takes ``seed`` and every knob as keywords, and its own ``check`` (if any)
    builds what each setting needs: bad values raise before anything runs."""
    if not callable(case):
        raise ParameterError(f"case={case!r} is invalid: must be a callable case(seed=..., **knobs), e.g. a "
                             "function, a PackerCase or a SolverCase")
    try:
        params = inspect.signature(case).parameters
    except (TypeError, ValueError):
        params = {}
    if params and not any(p.kind == p.VAR_KEYWORD for p in params.values()):
        given = ("seed", *knobs)
        missing = [n for n in given if n not in params or params[n].kind == params[n].POSITIONAL_ONLY]
        unset = [k for k, p in params.items() if p.default is p.empty and k not in given
                 and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        if missing or unset:
            raise ParameterError(f"case {plain(case)} is invalid for knobs {list(knobs)}: a sweep calls "
                                 f"case(seed=..., **knobs); it takes no keyword(s) {missing} and needs {unset} (make "
                                 f"them knobs or bind them with functools.partial); its parameters: {', '.join(params)}")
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
        return {"@class": type(obj).__qualname__, **plain(dataclasses.asdict(obj), strict)}
    if isinstance(obj, functools.partial):
        return {"partial": plain(obj.func, strict), "args": plain(obj.args, strict), "keywords": plain(obj.keywords, strict)}
    name = getattr(obj, "__qualname__", None)
    text = f"{getattr(obj, '__module__', '?')}:{name}" if name else repr(obj)
    if strict and ("<" in (name or "") or " at 0x" in text):
        raise ParameterError(f"case {text} is invalid with path=: it cannot be told apart from another "
                             f"{'lambda or local function' if name else 'object of its kind'} in the results "
                             "file; define the function with def at the top level of a module (or run without path=)")
    return text


def case_key(description: str, point: Mapping, seed: int) -> str:
    """The key of one case: the case's description, knob values, seed and porosim version."""
    text = json.dumps([description, dict(point), seed, porosim.__version__], sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:20]


# --- one case ------------------------------------------------------------------------------------
def _timed(case: Callable, point: Mapping, seed: int) -> tuple[Any, float]:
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
        out, wall = _timed(case, point, seed)
        for _ in range(repeat - 1):
            wall = min(wall, _timed(case, point, seed)[1])
    except Exception as exc:
        if raise_errors:
            raise
        return failed(exc, time.perf_counter() - start)
    values, meta = {}, {}
    for name, value in (out if isinstance(out, Mapping) else {"value": out}).items():
        parts = value if isinstance(value, tuple) else (value,)
        try:
            if not (isinstance(name, str) and name and name not in RESERVED and not name.startswith("error")
                    and 1 <= len(parts) <= 3):
                raise TypeError
            number, units, long_name = parts + (None, "1", name.replace("_", " "))[len(parts):]
            values[name], meta[name] = float(number), (str(units), str(long_name))
        except (TypeError, ValueError):
            raise ParameterError(f"output {name!r}={value!r} is invalid: must be a number, (number, units) or "
                                 f"(number, units, long_name), named other than {', '.join(RESERVED)} and "
                                 "not starting with 'error'") from None
    return {"status": 1, "outputs": values, "meta": meta, "wall_time": float(wall), "message": ""}


# --- the Dataset and its file ----------------------------------------------------------------------
def _var(output: str, knobs: Mapping) -> str:
    """An output's variable: its name, or ``<name>_result`` when a knob has that name."""
    return f"{output}_result" if output in knobs else output


def _dataset(records: Mapping, grid: list, knobs: Mapping, seeds: tuple, attrs: dict) -> xr.Dataset:
    dims, shape = (*knobs, "seed"), (*(len(v) for v, _ in knobs.values()), len(seeds))
    meta = {n: tuple(m) for rec in records.values() for n, m in rec["meta"].items()}
    values = {n: np.full(shape, np.nan) for n in meta}
    wall, status = np.full(shape, np.nan), np.zeros(shape, dtype=np.int8)
    keys, messages = np.full(shape, "", dtype=object), np.full(shape, "", dtype=object)
    for idx, _, _, key in grid:
        keys[idx] = key
        rec = records.get(key, {"status": 0, "wall_time": np.nan, "message": "", "outputs": {}})
        status[idx], wall[idx], messages[idx] = rec["status"], rec["wall_time"], rec["message"]
        for n, v in rec["outputs"].items():
            values[n][idx] = v
    coords = {n: (n, np.array(v), a) for n, (v, a) in knobs.items()}
    coords["seed"] = ("seed", np.array(seeds, dtype=np.int64), {"units": "1", "long_name": "random seed"})
    data = {_var(n, knobs): (dims, values[n], {"units": u, "long_name": ln, "porosim_study_output": n})
            for n, (u, ln) in meta.items()}
    data["wall_time"] = (dims, wall, {"units": "s", "long_name": "wall time of the case"})
    data["status"] = (dims, status, {"units": "1", "long_name": "case status", "flag_meanings": "failed not_run finished",
                                     "flag_values": np.array([-1, 0, 1], dtype=np.int8)})
    data["case_key"] = (dims, keys, {"long_name": "key of the case (case, knob values, seed, porosim version)"})
    data["message"] = (dims, messages, {"long_name": "error message of a failed case"})
    return xr.Dataset(data, coords=coords, attrs={
        **attrs, "Conventions": "CF-1.8", "source": f"porosim {porosim.__version__}", "cases": status.size,
        "cases_finished": int((status == 1).sum()), "cases_failed": int((status == -1).sum())})


def _add_error(ds: xr.Dataset, ref: Any, target: str | None, kind: str, knobs: Mapping) -> xr.Dataset:
    outputs = [v.attrs["porosim_study_output"] for v in ds.data_vars.values() if "porosim_study_output" in v.attrs]
    target = target or next(iter(outputs), None)
    if target not in outputs:
        return ds
    da, extra = ds[_var(target, knobs)], {}
    if callable(ref):
        seed = "seed" in inspect.signature(ref).parameters
        points = [dict(zip(da.dims, c)) for c in itertools.product(*(da[d].values.tolist() for d in da.dims))]
        vals = [ref(**{k: v for k, v in p.items() if k != "seed" or seed}) for p in points]
        refv, text = da.copy(data=np.reshape(np.asarray(vals, dtype=float), da.shape)), f"function {plain(ref)}"
    elif isinstance(ref, dict):
        refv, extra = da.sel(ref, drop=True), {"reference_case": json.dumps(ref)}
        text = f"the run at {', '.join(f'{k}={v!r}' for k, v in ref.items())} with the same seed"
    else:
        refv, text = ref, ("a DataArray" if isinstance(ref, xr.DataArray) else f"value {ref!r}")
    ds["error"] = (abs(da - refv) / (abs(refv) if kind == "relative" else 1.0)).transpose(*da.dims)
    ds["error"].attrs = {"units": "1" if kind == "relative" else da.attrs["units"], "output": target,
                         "long_name": f"{kind} error of {da.attrs['long_name']}", "reference": text,
                         "error_kind": kind, **extra}
    ds.attrs["target"] = target
    return ds


def _read(path: Path) -> dict[str, dict]:
    """The records of a study file, by case key."""
    ds = porosim.open_result(path)
    if "porosim_study" not in ds.attrs or "case_key" not in ds:
        raise FileFormatError(f"{str(path)!r} is a porosim result but not a study file: pass another path")
    outputs = {v.attrs["porosim_study_output"]: n for n, v in ds.data_vars.items() if "porosim_study_output" in v.attrs}
    meta = {o: (ds[v].attrs["units"], ds[v].attrs["long_name"]) for o, v in outputs.items()}
    status, records = ds["status"].values, {}
    for idx in zip(*np.nonzero(status)):
        vals = {o: float(ds[v].values[idx]) for o, v in outputs.items()} if status[idx] == 1 else {}
        records[str(ds["case_key"].values[idx])] = {
            "status": int(status[idx]), "wall_time": float(ds["wall_time"].values[idx]), "meta": meta,
            "message": str(ds["message"].values[idx]), "outputs": {o: v for o, v in vals.items() if not math.isnan(v)}}
    return records
