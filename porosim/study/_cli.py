"""Study files (TOML) and the ``porosim sweep`` command."""

from __future__ import annotations

import functools
import importlib
import inspect
import tomllib
from pathlib import Path
from typing import Any

from ..errors import SceneError
from ._cases import PackerCase, SolverCase
from ._report import plot, plot_response, summary
from ._sweep import sweep

#: sweep keywords a file cannot set: its [case] and [knobs], and the command's own
_NOT_IN_FILE = {"case", "knobs", "path", "progress", "title"}


def load(source: Any) -> tuple[dict, dict]:
    """The keywords of :func:`sweep` and the ``[output]`` table (``path``, ``figure``) of a
    study file (a path, or TOML text). Quantities may be strings with a unit of
    :mod:`porosim.units` (``"2 us"``); a packing file is found relative to the study file::

        title = "midpoint rule against n"
        [case]                    # one of: function = "module:attr" (params bound to it),
        function = "porosim.study:example_quadrature"   # packer = ... (domain, radii, params,
        params = {rule = "midpoint"}        # outputs), solver = ... (packing, params, effects,
        [knobs]                             # outputs); packing = {file = ...} or a packer table
        n = {values = [4, 16, 64], long_name = "cells"}
        [sweep]                   # any keyword of porosim.study.sweep but case, knobs, path
        seeds = 2
        reference = 3.141592653589793       # or {n = 64}: the finest setting
        [output]
        path = "quad.nc"
        figure = "quad.png"

    >>> kwargs, output = load('[case]\\nfunction = "math:hypot"\\n[knobs]\\nx = [1, 2]\\n[sweep]\\nseeds = 2\\n')
    >>> kwargs["case"].__name__, kwargs["knobs"], kwargs["seeds"], output
    ('hypot', {'x': [1, 2]}, 2, {})
    """
    from ..config import quantity
    text, base = (source, Path(".")) if isinstance(source, str) and "\n" in source else (Path(source).read_text(), Path(source).parent)
    try:
        config = quantity(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"study TOML is malformed: {exc}") from exc
    unknown = set(config) - {"title", "case", "knobs", "sweep", "output"}
    missing = {"case", "knobs"} - set(config)
    if unknown or missing:
        raise SceneError(f"study file has unknown table(s) {sorted(unknown)} or lacks {sorted(missing)}: it takes "
                         "title, [case], [knobs], [sweep] and [output]")
    options = dict(config.get("sweep", {}))
    allowed = set(inspect.signature(sweep).parameters) - _NOT_IN_FILE
    if set(options) - allowed:
        raise SceneError(f"[sweep] has unknown key(s) {sorted(set(options) - allowed)}; it takes {', '.join(sorted(allowed))}")
    output = dict(config.get("output", {}))
    if set(output) - {"path", "figure"}:
        raise SceneError(f"[output] has unknown key(s) {sorted(set(output) - {'path', 'figure'})}; it takes path, figure")
    return {"case": _case(dict(config["case"]), base), "knobs": config["knobs"], "title": config.get("title", ""),
            **options}, output


def _case(t: dict, base: Path) -> Any:
    kinds = [k for k in ("function", "packer", "solver") if k in t]
    allowed = {"function": {"params"}, "packer": {"domain", "radii", "params", "outputs"},
               "solver": {"packing", "params", "effects", "outputs"}}.get(kinds[0] if len(kinds) == 1 else "", set())
    if len(kinds) != 1 or set(t) - allowed - set(kinds):
        raise SceneError(f"[case] {t!r} is invalid: it needs exactly one of function, packer, solver, and "
                         f"then only {', '.join(sorted(allowed)) or 'their keys'}")
    if "outputs" in t:
        t["outputs"] = tuple(t["outputs"])
    if "function" in t:
        module, _, attr = t["function"].partition(":")
        try:
            func = functools.reduce(getattr, attr.split("."), importlib.import_module(module))
        except (ImportError, AttributeError, ValueError) as exc:
            raise SceneError(f"[case] function={t['function']!r} is invalid: cannot import it as 'module:attr' ({exc})") from exc
        return functools.partial(func, **t["params"]) if t.get("params") else func
    if "packer" in t:
        return PackerCase(**t)
    packing = t.get("packing")
    if isinstance(packing, dict) and set(packing) == {"file"}:
        t["packing"] = str(base / packing["file"])
    elif isinstance(packing, dict):
        t["packing"] = PackerCase(**packing)
    return SolverCase(**t)


def cmd_sweep(args: Any) -> int:
    kwargs, output = load(args.study)
    path = Path(args.output or output.get("path") or Path(args.study).with_suffix(".nc").name)
    figure = Path(args.figure or output.get("figure") or path.with_suffix(".png"))
    for key in ("client", "workers"):
        kwargs[key] = getattr(args, key) or kwargs.get(key)
    kwargs["retry_failed"] = args.retry_failed or kwargs.get("retry_failed", False)
    where = "in this process" if kwargs["client"] is None else f"on Dask ({kwargs['client']})"
    print(f"porosim: sweep {args.study} {where}; results in {path.resolve()}")
    ds = sweep(**kwargs, path=path, resume=not args.restart, progress=not args.quiet)
    print(f"{ds.attrs['cases_finished']} of {ds.attrs['cases']} cases finished ({ds.attrs['cases_reused']} from "
          f"the results file), {ds.attrs['cases_failed']} failed; wrote {path}")
    if "error" in ds:
        print(summary(ds))
        plot(ds, figure)
    elif ds.attrs["cases_finished"]:
        plot_response(ds, path=figure)
    print(f"wrote {figure}")
    return 0


def add_sweep_command(subparsers: Any) -> None:
    """Add ``porosim sweep STUDY.toml`` to the ``porosim`` command."""
    p = subparsers.add_parser("sweep", help="run a study file (error against wall time); resumes an interrupted one")
    p.add_argument("study", help="study TOML file (see porosim.study.load)")
    p.add_argument("-o", "--output", help="netCDF results file (default: [output] path, or STUDY.nc here)")
    p.add_argument("--figure", help="PNG of error against wall time (default: [output] figure, or beside the results)")
    p.add_argument("--client", help="'local' (a Dask LocalCluster here) or a scheduler address tcp://host:8786")
    p.add_argument("--workers", type=int, help="worker processes of a local cluster")
    p.add_argument("--restart", action="store_true", help="ignore the finished cases of the results file")
    p.add_argument("--retry-failed", action="store_true", help="run failed cases again")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
