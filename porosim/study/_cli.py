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
from ._report import plot, summary
from ._sweep import sweep


def load(source: Any) -> tuple[dict, dict]:
    """The keywords of :func:`sweep` and the ``[output]`` table (``path``, ``figure``) of a study
    file (a path or TOML text): ``title``; ``[case]``, ``function = "module:attr"`` (``params``
    bound to it) or the fields of a :class:`PackerCase` or :class:`SolverCase` (``packing =
    {file = ...}``, beside the study file, or a packer table); ``[knobs]``; ``[sweep]``, other
    keywords of :func:`sweep`. Quantities may be strings with units (``"2 us"``).

    >>> kwargs, output = load('[case]\\nfunction = "math:hypot"\\n[knobs]\\nx = [1, 2]\\n[sweep]\\nseeds = 2\\n')
    >>> kwargs["case"].__name__, kwargs["knobs"], kwargs["seeds"], output
    ('hypot', {'x': [1, 2]}, 2, {})
    """
    from ..config import quantity
    text = source if isinstance(source, str) and "\n" in source else Path(source).read_text()
    try:
        config = quantity(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"study TOML is malformed: {exc}") from exc
    options, output = dict(config.get("sweep", {})), dict(config.get("output", {}))
    allowed = set(inspect.signature(sweep).parameters) - {"case", "knobs", "path", "progress", "title"}
    for name, table, keys in (("study file", config, {"title", "case", "knobs", "sweep", "output"}),
                              ("[sweep]", options, allowed), ("[output]", output, {"path", "figure"})):
        if set(table) - keys or (table is config and {"case", "knobs"} - set(config)):
            raise SceneError(f"{name} has unknown key(s) {sorted(set(table) - keys)} or lacks [case] or [knobs]; "
                             f"it takes {', '.join(sorted(keys))}")
    case = _case(dict(config["case"]), Path(".") if text is source else Path(source).parent)
    return {"case": case, "knobs": config["knobs"], "title": config.get("title", ""), **options}, output


def _case(t: dict, base: Path) -> Any:
    """The case of a ``[case]`` table."""
    kind = [k for k in ("function", "packer", "solver") if k in t]
    if len(kind) != 1 or (kind == ["function"] and set(t) - {"function", "params"}):
        raise SceneError(f"[case] {t!r} is invalid: it needs exactly one of function (with params), packer, solver")
    if kind == ["function"]:
        module, _, attr = t["function"].partition(":")
        try:
            func = functools.reduce(getattr, attr.split("."), importlib.import_module(module))
        except (ImportError, AttributeError, ValueError) as exc:
            raise SceneError(f"[case] function={t['function']!r} is invalid: cannot import it as 'module:attr' ({exc})")
        return functools.partial(func, **t["params"]) if t.get("params") else func
    t = {**t, "outputs": tuple(t["outputs"])} if "outputs" in t else t
    if isinstance(t.get("packing"), dict):
        t["packing"] = str(base / t["packing"]["file"]) if set(t["packing"]) == {"file"} else PackerCase(**t["packing"])
    try:
        return (PackerCase if kind == ["packer"] else SolverCase)(**t)
    except TypeError as exc:
        raise SceneError(f"[case] {t!r} is invalid: {exc}") from exc


def cmd_sweep(args: Any) -> int:
    kwargs, output = load(args.study)
    path = Path(args.output or output.get("path") or Path(args.study).with_suffix(".nc").name)
    figure = Path(args.figure or output.get("figure") or path.with_suffix(".png"))
    kwargs.update(client=args.client or kwargs.get("client"), workers=args.workers or kwargs.get("workers"),
                  retry_failed=args.retry_failed or kwargs.get("retry_failed", False))
    print(f"porosim: sweep {args.study} {'on Dask' if kwargs['client'] else 'in this process'}; results in {path}")
    ds = sweep(**kwargs, path=path, resume=not args.restart, progress=not args.quiet)
    print(f"{ds.attrs['cases_finished']} of {ds.attrs['cases']} cases finished ({ds.attrs['cases_reused']} from "
          f"the results file), {ds.attrs['cases_failed']} failed; wrote {path}")
    if "error" in ds:
        print(summary(ds))
        print(f"wrote {plot(ds, figure)}")
    elif ds.attrs["cases_finished"] and len(kwargs["knobs"]) <= 2:  # a parameter study: xarray's own plot
        from matplotlib.figure import Figure
        fig, first = Figure(layout="constrained"), next(v for v in ds.data_vars.values() if "porosim_study_output" in v.attrs)
        first.mean("seed").plot.line(x=first.dims[0], marker="o", ax=fig.add_subplot())
        fig.savefig(figure)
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
