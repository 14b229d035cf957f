"""Study files (TOML) and the ``porosim sweep`` command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._report import plot, plot_response, summary
from ._study import Study


def load(source: Any) -> tuple[Study, dict]:
    """A :class:`Study` and its run options from a study TOML file (or TOML text).

    Layout::

        title = "LBM permeability against resolution"
        [case]                        # exactly one of function / packer / solver
        solver = "lbm"
        effects = ["flow"]
        outputs = ["permeability"]
        [case.params]                 # fixed keywords
        tolerance = 1e-6
        [case.packing]                # like a scene's [packing] (file = ..., or packer ...)
        file = "bed.nc"
        [knobs]                       # swept; a grid of every combination
        resolution = [16, 24, 32]     # or {values = [...], units = "s", long_name = "..."}
        [study]
        seeds = [0]
        reference = "finest"          # a number, "finest", or {output = number}
        target_error = 0.01
        [output]
        path = "sweep.nc"             # resumable results (default: <file stem>.nc)
        figure = "sweep.png"
        [run]                         # options of Study.run
        warmup = true                 # run the first case once, unrecorded (JIT)
        repeat = 1                    # keep the shortest wall time of this many runs
        errors = "record"             # or "raise"
        checkpoint = 0.0              # seconds between writes of the results file
        [dask]
        client = "local"              # or "tcp://host:8786"; absent: in this process
        workers = 2

    Quantities may be strings with units of :mod:`porosim.units` (``"2 us"``).
    """
    from ..config import load_toml, quantity
    from ..errors import SceneError
    config = load_toml(source)
    base = Path(config.pop("_base", "."))
    allowed = {"title", "description", "case", "knobs", "study", "run", "output", "dask"}
    extra = set(config) - allowed
    if extra:
        raise SceneError(f"study file has unknown table(s) {sorted(extra)}; it takes {', '.join(sorted(allowed))}")
    for key in ("case", "knobs"):
        if key not in config:
            raise SceneError(f"a study file needs a [{key}] table")
    case = quantity(dict(config["case"]))
    packing = case.get("packing")
    if isinstance(packing, dict) and "file" in packing and not Path(packing["file"]).is_absolute():
        case["packing"] = {**packing, "file": str(base / packing["file"])}
    knobs = {}
    for name, spec in config["knobs"].items():
        if isinstance(spec, dict) and "values" in spec:
            knobs[name] = {**spec, "values": quantity(spec["values"])}
        else:
            knobs[name] = quantity(spec)
    st = dict(config.get("study", {}))
    allowed_st = {"seeds", "reference", "target", "finest", "error", "target_error"}
    if set(st) - allowed_st:
        raise SceneError(f"[study] has unknown key(s) {sorted(set(st) - allowed_st)}; it takes {', '.join(sorted(allowed_st))}")
    study = Study(case, knobs, st.get("seeds", [0]), quantity(st.get("reference")),
                  target=st.get("target"), finest=quantity(st.get("finest")), error=st.get("error", "relative"),
                  target_error=st.get("target_error", 0.01), title=config.get("title", ""))
    run = dict(config.get("run", {}))
    allowed_run = {"warmup", "repeat", "errors", "checkpoint", "retry_failed"}
    if set(run) - allowed_run:
        raise SceneError(f"[run] has unknown key(s) {sorted(set(run) - allowed_run)}; it takes "
                         f"{', '.join(sorted(allowed_run))}")
    options = {**config.get("output", {}), **config.get("dask", {}), "run": run}
    return study, options


# --- the command line ----------------------------------------------------------------------
def cmd_sweep(args: Any) -> int:
    study, options = load(args.study)
    stem = Path(args.study).stem
    path = Path(args.output or options.get("path") or f"{stem}.nc")
    figure = Path(args.figure or options.get("figure") or path.with_suffix(".png"))
    client = args.client or options.get("client")
    workers = args.workers or options.get("workers")
    n = len(study.seeds) * int(np.prod([len(k.values) for k in study.knobs]))
    where = "in this process" if client is None else f"on Dask ({client})"
    done = 0
    if path.exists() and not args.restart:
        from ._study import _read_records
        done = len({c[3] for c in study.cases()} & set(_read_records(path)))
    print(f"porosim: sweep {args.study}: {n} cases {where}"
          f"{f' ({done} already finished)' if done else ''}; results in {path.resolve()}")
    run = dict(options.get("run", {}))
    run["retry_failed"] = args.retry_failed or bool(run.get("retry_failed", False))
    ds = study.run(client=client, path=path, progress=not args.quiet, resume=not args.restart,
                   workers=workers, **run)
    print(f"{ds.attrs['cases_finished']} finished, {ds.attrs['cases_failed']} failed; wrote {path}")
    if "error" in ds:
        print(summary(ds))
        plot(ds, figure)
        print(f"wrote {figure}")
    elif ds.attrs["cases_finished"]:  # a parameter study: the first output against the first knob
        plot_response(ds, path=figure)
        print(f"wrote {figure}")
    return 0


def add_sweep_command(subparsers: Any) -> None:
    """Add ``porosim sweep STUDY.toml`` to the ``porosim`` command's sub-commands."""
    p = subparsers.add_parser("sweep", help="run a parameter study file (accuracy against wall time); "
                                            "resumes an interrupted one")
    p.add_argument("study", help="study TOML file (see porosim.study.load)")
    p.add_argument("-o", "--output", help="netCDF results file (default: the file's [output] path or STUDY.nc)")
    p.add_argument("--figure", help="PNG of error against wall time (default: next to the results)")
    p.add_argument("--client", help="'local' for a Dask LocalCluster here, or a scheduler address "
                                    "(tcp://host:8786); default: the file's [dask] or this process")
    p.add_argument("--workers", type=int, help="workers of a local cluster")
    p.add_argument("--restart", action="store_true", help="ignore finished cases in the results file")
    p.add_argument("--retry-failed", action="store_true", help="run failed cases again")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
