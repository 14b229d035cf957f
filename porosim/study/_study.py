"""The :class:`Study` (a case, knobs, seeds, a reference), :func:`sweep`, and its resumable file."""

from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import xarray as xr

from ..errors import FileFormatError, ParameterError, PorosimError
from ._cases import _execute, _knobs, _ref_of, _seeds, make_case, plain

log = logging.getLogger("porosim.study")
STUDY_FORMAT_VERSION = 1
#: knob names (or their last ``_``-separated word) for which a smaller value is more accurate
SMALLER_IS_FINER = ("dt", "step", "tolerance", "tol", "rho", "gap", "contact", "dx", "h",
                    "spacing", "eps", "epsilon", "threshold")


# --- the study -------------------------------------------------------------------------
def _smaller_is_finer(name: str) -> bool:
    last = name.rsplit(".", 1)[-1].lower()
    return last in SMALLER_IS_FINER or last.split("_")[-1] in SMALLER_IS_FINER


class Study:
    """A parameter study: a case, knobs, seeds and a reference.

    Parameters
    ----------
    case : callable, str, FunctionCase, PackerCase, SolverCase or dict
        What one case computes (see :func:`make_case`).
    knobs : dict
        ``{name: [values...]}`` or ``{name: {"values": [...], "units": "s", "long_name": ...}}``;
        every combination is run (a grid). The first knob labels the points of a curve;
        each combination of the others is a curve.
    seeds : list of int or int
        Repeats; an integer n means ``range(n)``.
    reference : float, callable, "finest", dict or None
        What the error is measured against: a number; a function of the knobs (and of
        ``seed`` if it takes one) giving the exact value; ``"finest"``, the run with the most
        accurate knob values and the same seed; or a dict ``{output: reference}`` for several
        outputs. ``None``: no error.
    target : str
        The output whose error is ``error`` (default: the first output, or the first key
        of a reference dict); other outputs of a reference dict get ``error_<name>``.
    finest : dict
        For ``reference="finest"``: per knob ``"max"``, ``"min"``, a value, or ``"each"``
        (that knob groups runs: each of its values has its own reference). Defaults:
        ``"min"`` for knobs named like a step or tolerance (:data:`SMALLER_IS_FINER`),
        ``"max"`` for other numeric knobs, ``"each"`` for string knobs.
    error : "relative" or "absolute"
    target_error : float
        The accuracy :func:`summary` asks for (0.01 = 1 %).
    title : str
    """

    def __init__(self, case: Any, knobs: Any, seeds: Any = (0,), reference: Any = None, *,
                 target: str | None = None, finest: Mapping | None = None, error: str = "relative",
                 target_error: float = 0.01, title: str = "") -> None:
        from ..validate import check_choice, check_positive
        self.case = make_case(case)
        self.knobs = _knobs(knobs)
        self.seeds = _seeds(seeds)
        self.error = check_choice("error", error, ("relative", "absolute"))
        self.target_error = check_positive("target_error", target_error)
        self.title = str(title)
        if isinstance(reference, Mapping):
            if not reference:
                raise ParameterError("reference={} is invalid: name at least one output")
            self.reference = {str(k): self._check_reference(v) for k, v in reference.items()}
            self.target = target or next(iter(self.reference))
            if self.target not in self.reference:
                raise ParameterError(f"target={self.target!r} is invalid: reference has only {sorted(self.reference)}")
        else:
            self.reference = self._check_reference(reference)
            self.target = target or self.case.default_target()
        self.finest = self._check_finest(finest or {})
        self.case.check(self.knobs)

    # -- validation --
    def _check_reference(self, ref: Any) -> Any:
        if ref is None or ref == "finest" or callable(ref):
            return ref
        if isinstance(ref, (int, float, np.number)) and not isinstance(ref, bool):
            if not math.isfinite(ref):
                raise ParameterError(f"reference={ref!r} is invalid: must be finite")
            if ref == 0 and self.error == "relative":
                raise ParameterError("reference=0 is invalid with error='relative': use error='absolute'")
            return float(ref)
        raise ParameterError(f"reference={ref!r} is invalid: must be a number, a function of the "
                             "knobs, 'finest', a dict {output: reference} or None")

    def _check_finest(self, finest: Mapping) -> dict:
        names = {k.name: k for k in self.knobs}
        unknown = set(finest) - set(names)
        if unknown:
            raise ParameterError(f"finest={dict(finest)!r} is invalid: {sorted(unknown)} are not knobs "
                                 f"({', '.join(names)})")
        out = {}
        for name, knob in names.items():
            choice = finest.get(name)
            if choice is None:
                choice = ("min" if _smaller_is_finer(name) else "max") if knob.numeric else "each"
            if choice in ("min", "max"):
                if not knob.numeric:
                    raise ParameterError(f"finest[{name!r}]={choice!r} is invalid: knob {name!r} has "
                                         "string values; give one of them or 'each'")
                choice = (min if choice == "min" else max)(knob.values)
            elif choice != "each" and choice not in knob.values:
                raise ParameterError(f"finest[{name!r}]={choice!r} is invalid: must be 'min', 'max', "
                                     f"'each' or one of {list(knob.values)}")
            out[name] = choice
        return out

    # -- cases --
    def describe(self) -> dict:
        return {"case": self.case.describe(),
                "knobs": {k.name: {"values": list(k.values), "units": k.units, "long_name": k.long_name}
                          for k in self.knobs},
                "seeds": list(self.seeds)}

    def case_key(self, point: Mapping, seed: int) -> str:
        """A key that identifies one case (the case spec, its knob values and seed)."""
        text = json.dumps(plain({"case": self.case.describe(), "knobs": dict(point), "seed": seed}),
                          sort_keys=True, default=repr)
        return hashlib.sha1(text.encode()).hexdigest()[:20]

    def cases(self) -> list[tuple[tuple[int, ...], dict, int, str]]:
        """``(index, knob values, seed, key)`` of every case, seed by seed."""
        names = [k.name for k in self.knobs]
        out = []
        for s_i, seed in enumerate(self.seeds):
            for idx in itertools.product(*(range(len(k.values)) for k in self.knobs)):
                point = {n: k.values[i] for n, k, i in zip(names, self.knobs, idx)}
                out.append((idx + (s_i,), point, seed, self.case_key(point, seed)))
        return out

    # -- running --
    def run(self, *, client: Any = None, path: Any = None, progress: bool = True, resume: bool = True,
            retry_failed: bool = False, errors: str = "record", workers: int | None = None,
            warmup: bool = False, checkpoint: float = 0.0, repeat: int = 1) -> xr.Dataset:
        """Run every case not already finished in ``path``; returns the Dataset.

        ``client``: None (in this process), ``"local"`` (a new ``LocalCluster``, ``workers``
        processes, closed at the end), a ``distributed.Client``, a cluster object or a
        scheduler address. ``path``: netCDF file written after every finished case; with
        ``resume`` its finished cases are reused (``retry_failed`` re-runs failed ones).
        ``errors``: ``"record"`` keeps going when a case fails (its message is stored in
        ``message``, its outputs are NaN); ``"raise"`` stops. Bad input (``ParameterError``)
        always raises. ``warmup``: run the first pending case once, unrecorded, in this
        process or on every worker, so that imports and JIT compilation do not count in
        the first case's wall time. ``checkpoint``: write ``path`` at most once per this many
        seconds (0: after every case; the last write always happens) — for many tiny cases.
        ``repeat``: run each case this many times and keep the shortest wall time (the
        outputs are the first run's) — steadier accuracy-cost curves for cheap cases.
        """
        from ..validate import check_choice, check_int, check_positive
        check_choice("errors", errors, ("record", "raise"))
        repeat = check_int("repeat", repeat, minimum=1)
        path = None if path is None else Path(path)
        records: dict[str, dict] = {}
        if path is not None and resume and path.exists():
            records = _read_records(path)
        cases = self.cases()
        wanted = {c[3] for c in cases}
        records = {k: r for k, r in records.items() if k in wanted and (r["status"] == 1 or
                                                                        (r["status"] == -1 and not retry_failed))}
        pending = [c for c in cases if c[3] not in records]
        self._records = records
        bar = _progress(len(cases), len(cases) - len(pending), progress, self.title or "sweep")
        writer = _Writer(self, path, check_positive("checkpoint", checkpoint, allow_zero=True))

        def done(key: str, point: Mapping, seed: int, rec: dict) -> None:
            """Record a finished case (once), save, report a failure, check the outputs."""
            if key in records:
                return
            records[key] = rec
            writer.write(records)
            bar.update(1)
            if rec["status"] == -1:
                setting = ", ".join(f"{k}={v!r}" for k, v in point.items())
                log.warning("porosim.study: case %s, seed=%d failed: %s", setting, seed, rec["message"])
            self._check_outputs(rec)
        try:
            if pending:
                if client is None:
                    if warmup:  # once, unrecorded: imports, JIT compilation and caches
                        _execute(self.case, pending[0][1], pending[0][2], False)
                    for _, point, seed, key in pending:
                        done(key, point, seed, _execute(self.case, point, seed, errors == "raise", repeat))
                else:
                    from ._dask import run_dask
                    run_dask(self, pending, client, workers, errors == "raise", done, warmup, repeat)
        finally:
            bar.close()
            writer.write(records, force=True)
        self.dataset = self.assemble(records)
        return self.dataset

    # -- results --
    def assemble(self, records: Mapping[str, dict]) -> xr.Dataset:
        """The Dataset of the cases in ``records`` (missing ones are NaN with status 0)."""
        dims = tuple(k.name for k in self.knobs) + ("seed",)
        shape = tuple(len(k.values) for k in self.knobs) + (len(self.seeds),)
        names: dict[str, tuple[str, str]] = {}
        for rec in records.values():
            for n in rec["outputs"]:
                names.setdefault(n, tuple(rec["meta"].get(n, ("1", n))))
        values = {n: np.full(shape, np.nan) for n in names}
        wall = np.full(shape, np.nan)
        status = np.zeros(shape, dtype=np.int8)
        keys = np.full(shape, "", dtype=object)
        messages = np.full(shape, "", dtype=object)
        for idx, _, _, key in self.cases():
            keys[idx] = key
            rec = records.get(key)
            if rec is None:
                continue
            status[idx], wall[idx], messages[idx] = rec["status"], rec["wall_time"], rec["message"]
            for n, v in rec["outputs"].items():
                values[n][idx] = v
        coords = {}
        for k in self.knobs:
            coords[k.name] = (k.name, np.array(k.values), {"units": k.units, "long_name": k.long_name})
        coords["seed"] = ("seed", np.array(self.seeds, dtype=np.int64), {"units": "1", "long_name": "random seed"})
        data = {self.variable(n): (dims, values[n], {"units": u, "long_name": ln, "porosim_study_role": "output",
                                                     "porosim_study_output": n})
                for n, (u, ln) in names.items()}
        data["wall_time"] = (dims, wall, {"units": "s", "long_name": "wall time of the case"})
        data["status"] = (dims, status, {"units": "1", "long_name": "case status",
                                         "flag_values": np.array([-1, 0, 1], dtype=np.int8),
                                         "flag_meanings": "failed not_run finished"})
        data["case_key"] = (dims, keys, {"long_name": "key identifying the case (spec, knobs, seed)"})
        data["message"] = (dims, messages, {"long_name": "error message of a failed case"})
        ds = xr.Dataset(data, coords=coords)
        from .._version import __version__
        from ..io import FORMAT_VERSION
        ds.attrs.update({
            "porosim_format": "result", "porosim_format_version": FORMAT_VERSION,
            "Conventions": "CF-1.8", "title": self.title or "porosim study",
            "source": f"porosim {__version__}", "porosim_study": json.dumps(plain(self.describe()),
                                                                          default=repr),
            "porosim_study_version": STUDY_FORMAT_VERSION,
            "knobs": ",".join(k.name for k in self.knobs), "target_error": self.target_error,
            "cases": int(status.size), "cases_finished": int((status == 1).sum()),
            "cases_failed": int((status == -1).sum()),
        })
        return self._add_errors(ds)

    def variable(self, output: str) -> str:
        """The Dataset variable of ``output``: its name, or ``<name>_result`` when a knob has
        that name (a packer's requested ``volume_fraction`` against the packed one)."""
        return f"{output}_result" if any(k.name == output for k in self.knobs) else output

    def _check_outputs(self, record: Mapping) -> None:
        """Stop early (after the first finished case) if a referenced output does not exist."""
        if record["status"] != 1 or self.reference is None:
            return
        wanted = list(self.reference) if isinstance(self.reference, dict) else [self.target]
        missing = [n for n in wanted if n is not None and n not in record["outputs"]]
        if missing:
            raise ParameterError(f"target/reference output(s) {missing} are not among the case's outputs "
                                 f"{sorted(record['outputs'])}")

    def _reference_values(self, da: xr.DataArray, ref: Any) -> tuple[Any, str, dict | None]:
        if callable(ref):
            takes_seed = "seed" in inspect.signature(ref).parameters
            out = xr.full_like(da, np.nan)
            for idx in itertools.product(*(range(n) for n in da.shape)):
                sel = {d: da[d].values[i].item() for d, i in zip(da.dims, idx)}
                seed = sel.pop("seed")
                out[idx] = ref(**sel, seed=seed) if takes_seed else ref(**sel)
            return out, f"analytic: {_ref_of(ref)}", None
        if ref == "finest":
            sel = {k: v for k, v in self.finest.items() if v != "each"}
            desc = ", ".join(f"{k}={v}" for k, v in sel.items())
            each = [k for k, v in self.finest.items() if v == "each"]
            text = f"finest run ({desc}) of the same seed" + (f", for each {', '.join(each)}" if each else "")
            return da.sel(sel, drop=True), text, sel
        return ref, f"value {ref!r}", None

    def _add_errors(self, ds: xr.Dataset) -> xr.Dataset:
        if self.reference is None:
            return ds
        refs = self.reference if isinstance(self.reference, dict) else {self.target: self.reference}
        for name, ref in refs.items():
            if name is None:
                outputs = [v.attrs["porosim_study_output"] for v in ds.data_vars.values()
                           if v.attrs.get("porosim_study_role") == "output"]
                if not outputs:
                    return ds
                name = self.target = outputs[0]
            if self.variable(name) not in ds:
                continue
            da = ds[self.variable(name)]
            refv, text, ref_case = self._reference_values(da, ref)
            err = abs(da - refv)
            if self.error == "relative":
                err = err / abs(refv)
            var = "error" if name == self.target else f"error_{name}"
            ds[var] = err.transpose(*da.dims)
            ds[var].attrs = {"units": "1" if self.error == "relative" else da.attrs.get("units", "1"),
                             "long_name": (da.attrs.get("long_name", name) if ref is not None and
                                           not callable(ref) and ref == 0.0 else
                                           f"{self.error} error of {da.attrs.get('long_name', name)}"),
                             "reference": text, "output": name, "error_kind": self.error}
            if ref_case is not None:
                ds[var].attrs["reference_case"] = json.dumps(ref_case)
        ds.attrs["target"] = self.target or ""
        return ds

    def plot(self, path: Any = None, **kwargs: Any):
        """:func:`plot` of the last run's Dataset."""
        from ._report import plot
        return plot(self._last(), path, **kwargs)

    def summary(self, **kwargs: Any) -> str:
        """:func:`summary` of the last run's Dataset."""
        from ._report import summary
        return summary(self._last(), **kwargs)

    def _last(self) -> xr.Dataset:
        if getattr(self, "dataset", None) is None:
            raise PorosimError("this study has not run yet: call run() first")
        return self.dataset

    @classmethod
    def from_toml(cls, source: Any) -> tuple["Study", dict]:
        """A study and its run options (``path``, ``figure``, ``client``, ``workers``) from a
        study file; see :func:`load`."""
        from ._cli import load
        return load(source)

    def __repr__(self) -> str:
        knobs = ", ".join(f"{k.name}={list(k.values)}" for k in self.knobs)
        return f"Study({self.case.describe()['kind']} case, {knobs}, seeds={list(self.seeds)})"


def sweep(case: Any, knobs: Any, seeds: Any = (0,), reference: Any = None, *, client: Any = None,
          path: Any = None, progress: bool = True, target: str | None = None,
          finest: Mapping | None = None, error: str = "relative", target_error: float = 0.01,
          resume: bool = True, retry_failed: bool = False, errors: str = "record",
          workers: int | None = None, warmup: bool = False, checkpoint: float = 0.0,
          repeat: int = 1, title: str = "") -> xr.Dataset:
    """Run a study and return its Dataset (dims: the knobs, then ``seed``).

    The Dataset holds each output, ``wall_time`` (s), ``error`` (of ``target`` against
    ``reference``), ``status`` (1 finished, -1 failed, 0 not run), ``case_key`` and
    ``message``. See :class:`Study` for the study's parameters and :meth:`Study.run` for
    ``client``, ``path``, ``resume``, ``retry_failed``, ``errors``, ``workers``, ``warmup``,
    ``checkpoint`` and ``repeat``.

    >>> import math, porosim
    >>> ds = porosim.study.sweep("porosim.study:example_quadrature",
    ...                          knobs={"n": [10, 100], "rule": ["midpoint", "stratified"]},
    ...                          seeds=2, reference=math.pi, progress=False)
    >>> dict(ds["error"].sizes)
    {'n': 2, 'rule': 2, 'seed': 2}
    """
    study = Study(case, knobs, seeds, reference, target=target, finest=finest, error=error,
                  target_error=target_error, title=title)
    return study.run(client=client, path=path, progress=progress, resume=resume,
                     retry_failed=retry_failed, errors=errors, workers=workers, warmup=warmup,
                     checkpoint=checkpoint, repeat=repeat)


# --- files -----------------------------------------------------------------------------
class _Writer:
    def __init__(self, study: Study, path: Path | None, interval: float = 0.0) -> None:
        self.study, self.path, self.interval, self.last, self.count = study, path, interval, -math.inf, -1

    def write(self, records: Mapping, force: bool = False) -> None:
        if self.path is None or (len(records) == self.count and force):
            return
        now = time.monotonic()
        if force or now - self.last >= self.interval:
            from ..io import write_result
            write_result(self.study.assemble(records), self.path)
            self.last, self.count = now, len(records)


def _read_records(path: Path) -> dict[str, dict]:
    from ..io import open_result
    ds = open_result(path)
    if "porosim_study" not in ds.attrs or "case_key" not in ds:
        raise FileFormatError(f"{str(path)!r} is a porosim result but not a study file: pass another path")
    outputs = {v.attrs.get("porosim_study_output", n): n for n, v in ds.data_vars.items()
               if v.attrs.get("porosim_study_role") == "output"}
    records = {}
    status = ds["status"].values
    for idx in zip(*np.nonzero(status != 0)):
        key = str(ds["case_key"].values[idx])
        vals = {n: float(ds[var].values[idx]) for n, var in outputs.items()}
        records[key] = {"status": int(status[idx]), "wall_time": float(ds["wall_time"].values[idx]),
                        "message": str(ds["message"].values[idx]),
                        "outputs": {n: v for n, v in vals.items() if not math.isnan(v)} if status[idx] == 1 else {},
                        "meta": {n: (ds[v].attrs.get("units", "1"), ds[v].attrs.get("long_name", n))
                                 for n, v in outputs.items()}}
    return records


def _progress(total: int, done: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm
    return tqdm(total=total, initial=done, disable=not enabled, desc=desc, unit="case")

