"""Reading a sweep's Dataset: the fastest setting that reaches a target error, and plots."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import ParameterError


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _pct(ds: xr.Dataset, err: float) -> str:  # an error as text, in % when it is dimensionless
    return f"{100 * err:.3g} %" if ds["error"].attrs.get("units", "1") == "1" else f"{err:.3g}"


def _curves(ds: xr.Dataset):
    """Per curve (a setting of the knobs after the first): that setting, the first knob and its
    values, the mean wall time, the worst and best error over seeds, which point is the reference."""
    if "error" not in ds:
        raise ParameterError("the Dataset has no 'error': run the sweep with a reference")
    primary, *others = [d for d in ds["error"].dims if d != "seed"]
    ref = json.loads(ds["error"].attrs.get("reference_case", "{}"))
    arrays = (ds["wall_time"].mean("seed"), ds["error"].max("seed", skipna=False), ds["error"].min("seed", skipna=False))
    xs = ds[primary].values.tolist()
    for combo in itertools.product(*(ds[o].values.tolist() for o in others)):
        sel = dict(zip(others, combo))
        is_ref = np.array([bool(ref) and all({primary: x, **sel}.get(k) == v for k, v in ref.items()) for x in xs])
        yield (sel, primary, xs, *(a.sel(sel).transpose(primary).values for a in arrays), is_ref)


def fastest(ds: xr.Dataset, target_error: float | None = None) -> list[dict]:
    """Per curve, the cheapest setting whose worst error over seeds is at most ``target_error``
    (default: the sweep's); the reference run itself does not count. Each item has ``curve``
    (the other knobs' values), ``knob``, ``value`` (None if no setting reaches the target),
    ``wall_time`` (s), ``error``, and ``best`` (the most accurate: value, error, wall time).

    >>> import math, porosim.study as study
    >>> ds = study.sweep(study.example_quadrature, {"n": [2, 10, 1000]}, reference=math.pi)
    >>> ds["wall_time"][:] = [[1.0], [2.0], [3.0]]   # n=2 is 4.6 % off, n=10 0.52 %
    >>> fastest(ds)[0]["value"], summary(ds)
    (10, 'n=10 reaches 1 % fastest (2 s, error 0.522 %)')
    """
    goal = float(ds.attrs.get("target_error", 0.01) if target_error is None else target_error)
    out = []
    for sel, primary, xs, wall, worst, _, is_ref in _curves(ds):
        ok = np.isfinite(worst) & np.isfinite(wall) & ~is_ref
        item = dict(curve=sel, knob=primary, value=None, wall_time=np.nan, error=np.nan, best=None, target_error=goal)
        if ok.any():
            i = int(np.nanargmin(np.where(ok, worst, np.nan)))
            item["best"] = (xs[i], float(worst[i]), float(wall[i]))
            if (ok & (worst <= goal)).any():
                i = int(np.nanargmin(np.where(ok & (worst <= goal), wall, np.nan)))
                item.update(value=xs[i], wall_time=float(wall[i]), error=float(worst[i]))
        out.append(item)
    return out


def _line(ds: xr.Dataset, it: dict) -> str:
    head = ", ".join(f"{k}={_fmt(v)}" for k, v in it["curve"].items()) + (": " if it["curve"] else "")
    goal = _pct(ds, it["target_error"])
    if it["value"] is not None:
        return (f"{head}{it['knob']}={_fmt(it['value'])} reaches {goal} fastest ({it['wall_time']:.3g} s, "
                f"error {_pct(ds, it['error'])})")
    if it["best"] is None:
        return f"{head}no finished case to compare"
    v, e, t = it["best"]
    return f"{head}no setting reaches {goal} (best {it['knob']}={_fmt(v)}: {_pct(ds, e)} in {t:.3g} s)"


def summary(ds: xr.Dataset, target_error: float | None = None) -> str:
    """One line per curve: which setting reaches the target error fastest (the worst seed
    counts); then the fastest overall, the failed cases, and a reference run that failed."""
    items = fastest(ds, target_error)
    lines = [_line(ds, it) for it in items]
    reached = [it for it in items if it["value"] is not None]
    if len(items) > 1 and reached:
        b = min(reached, key=lambda it: it["wall_time"])
        setting = ", ".join(f"{k}={_fmt(v)}" for k, v in {**b["curve"], b["knob"]: b["value"]}.items())
        lines.append(f"fastest overall: {setting} ({b['wall_time']:.3g} s)")
    if ds.attrs.get("cases_failed"):
        lines.append(f"{ds.attrs['cases_failed']} case(s) failed (see the 'message' variable)")
    ref = json.loads(ds["error"].attrs.get("reference_case", "{}"))
    if ref and bool((ds["status"].sel(ref) != 1).any()):
        lines.append(f"the reference run ({', '.join(f'{k}={_fmt(v)}' for k, v in ref.items())}) did not "
                     "finish for every seed: those seeds have no error")
    return "\n".join(lines)


def plot(ds: xr.Dataset, path: Any = None, *, target_error: float | None = None, ax: Any = None,
         title: str | None = None, dpi: int = 120) -> Any:
    """Error against wall time, log-log: a curve per setting of the knobs after the first, its
    points labelled by the first knob, the marker the worst seed, the bar down to the best; the
    target error dashed, the fastest setting reaching it ringed, :func:`summary` lines in the
    legend; errors of 0 (the reference run) have no place on a log axis. Returns ``path`` (a
    PNG is written) if given, else the ``Figure`` (the ``Axes`` if ``ax`` is given)."""
    goal = float(ds.attrs.get("target_error", 0.01) if target_error is None else target_error)
    fig = None
    if ax is None:
        from matplotlib.figure import Figure
        fig = Figure(figsize=(7.0, 5.4), layout="constrained")
        ax = fig.add_subplot()
    drawn = False  # anything with a positive error and wall time: log axes need one
    for n, (item, (_, primary, xs, wall, worst, best, _)) in enumerate(zip(fastest(ds, goal), _curves(ds))):
        ok, color = np.isfinite(wall) & (wall > 0) & np.isfinite(worst) & (worst > 0), f"C{n % 10}"
        drawn |= bool(ok.any())
        ax.plot(wall[ok], worst[ok], "o-", color=color, label=_line(ds, item))
        ax.vlines(wall[ok], np.where(best[ok] > 0, best[ok], worst[ok]), worst[ok], color=color, alpha=0.5)
        for x, y, v in zip(wall[ok], worst[ok], np.asarray(xs, dtype=object)[ok]):
            ax.annotate(_fmt(v), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8, color=color)
        if item["value"] is not None and item["error"] > 0:
            ax.plot([item["wall_time"]], [item["error"]], "o", ms=13, mfc="none", color=color)
    knob = ds[next(d for d in ds["error"].dims if d != "seed")]
    units = "" if knob.attrs.get("units", "1") == "1" else f" ({knob.attrs['units']})"
    ax.axhline(goal, ls="--", color="0.5", lw=1, label=f"target {_pct(ds, goal)}")
    ax.set(xscale="log" if drawn else "linear", yscale="log", xlabel="wall time per case (s), mean over seeds",
           ylabel=f"{ds['error'].attrs['long_name']} (worst seed)")
    if not drawn:
        ax.text(0.5, 0.5, "no finished case with an error above 0", transform=ax.transAxes, ha="center")
    ax.set_title(f"{ds.attrs.get('title', '')}\npoints labelled by {knob.attrs.get('long_name', knob.name)}{units}"
                 if title is None else title, fontsize=10)
    ax.grid(True, which="both", alpha=0.2)
    ax.legend(fontsize=7)
    if fig is not None and path is not None:
        fig.savefig(path, dpi=dpi)
    return ax if fig is None else fig if path is None else Path(path)
