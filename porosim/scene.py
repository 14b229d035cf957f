"""Scenes: a packing and the effects asked for; only the solvers those need are run.

The whole scene is checked before anything runs (:func:`porosim.preflight.prepare`).

>>> scene = Scene(packing, effects=["flow"], lbm={"resolution": 64})   # doctest: +SKIP
>>> print(scene.plan())      # which solvers and terms, before anything runs  # doctest: +SKIP
>>> ds = scene.run()                                                          # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import TYPE_CHECKING, Any

from .errors import SceneError
from .packing import Packing
from .preflight import _choose, _effects, _split, prepare
from .registry import effect_providers


if TYPE_CHECKING:
    import xarray as xr


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a scene will run: per solver, the effects it simulates and its options."""

    steps: tuple[tuple[str, tuple[str, ...], dict[str, Any]], ...]

    @property
    def solvers(self) -> list[str]:
        return [name for name, _, _ in self.steps]

    def __str__(self) -> str:
        if not self.steps:
            return "plan: no effects asked for; nothing to simulate"
        lines = ["plan:"]
        for name, effects, options in self.steps:
            opts = ", ".join(f"{k}={v!r}" for k, v in options.items()) or "defaults"
            lines.append(f"  solver {name!r}: effects {', '.join(effects)} ({opts})")
        return "\n".join(lines)


class Scene:
    """A packing, the effects to simulate on it, and the solvers' options.

    The whole scene is checked here, before anything runs (:func:`~porosim.preflight.prepare`): unknown or
    ambiguous effects, unknown solver names, and each needed solver's options (values out
    of range, options that do not suit the effects or the packing's domain).

    Parameters
    ----------
    packing : Packing
    effects : list of str
        e.g. ``["flow"]`` or ``["laser", "conduction", "convection", "bonding"]``; ``[]``
        for none.
    **solvers : dict or Solver
        Per solver name, its keyword parameters (``lbm={"resolution": 64}``) or a built
        :class:`~porosim.Solver` (``lbm=porosim.solver("lbm", resolution=64)``; a solver
        that is not registered is given this way under its ``name``). A name that is no
        installed solver is an error listing the installed ones, raised here.
    """

    def __init__(self, packing, effects: Any = (), **solvers: Any) -> None:
        if not isinstance(packing, Packing):
            raise SceneError(f"packing={packing!r} is invalid: must be a porosim Packing")
        self.packing = packing
        self.effects = _effects(effects)
        self.solver_options, self.solvers = _split(solvers)
        self._runners = prepare(self.effects, packing.domain, **solvers)

    def _providers(self) -> dict[str, list[str]]:
        providers = effect_providers()
        for name, given in self.solvers.items():
            for effect in type(given).effects:
                providers[effect] = sorted(set(providers.get(effect, [])) | {name})
        return providers

    def plan(self) -> Plan:
        """Which solvers will run and for which effects (nothing runs)."""
        given = set(self.solver_options) | set(self.solvers)
        chosen = _choose(self.effects, given, self._providers())
        unused = sorted(given - set(chosen))
        if unused:
            warnings.warn(f"options given for solver(s) {unused} that no requested effect needs; "
                          "they are ignored", stacklevel=2)
        return Plan(tuple((name, tuple(effects), self._options(name))
                          for name, effects in chosen.items()))

    def _options(self, name: str) -> dict[str, Any]:
        if name in self.solvers:
            return self.solvers[name].get_params()
        return dict(self.solver_options.get(name, {}))

    def run(self, *, progress: bool = False) -> xr.Dataset:
        """Run each needed solver once and merge their Datasets (:func:`merge_results`)."""
        plan = self.plan()
        if not plan.steps:
            raise SceneError("the scene asks for no effects: give effects=[...]")
        results = [self._runners[name].run(self.packing, effects, progress=progress)
                   for name, effects, _ in plan.steps]
        ds = results[0] if len(results) == 1 else merge_results(results)
        ds.attrs["scene_effects"] = ",".join(self.effects)
        return ds

    # --- TOML -----------------------------------------------------------------------
    @classmethod
    def from_toml(cls, source: Any) -> "Scene":
        """A scene from a TOML file (or a TOML string); see :mod:`porosim.config`. The
        scene is checked before its packing is packed or read."""
        from .config import load_toml, scene_parts
        packing, effects, options, _ = scene_parts(load_toml(source))
        return cls(packing, effects=effects, **options)


def _first_wins(attrs_list: list[dict[str, Any]], context: Any = None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for attrs in attrs_list:
        for key, value in attrs.items():
            out.setdefault(key, value)
    return out


def merge_results(results: list[xr.Dataset]) -> xr.Dataset:
    """One Dataset from several solvers' results.

    Every variable and coordinate keeps its own attributes (``units``, ``long_name``; where
    two solvers share a coordinate, the first one's). The global attributes say what ran:
    ``solver`` and ``effects`` joined with commas, ``wall_time`` the sum (s), the common
    ``porosim_version`` and ``Conventions``, the solvers' ``source`` joined by ``; ``, and
    every solver's own attributes under ``"<solver>:<key>"``.
    """
    import xarray as xr
    ds = xr.merge(results, combine_attrs=_first_wins, join="outer", compat="no_conflicts")
    attrs: dict[str, Any] = {}
    for key in ("Conventions", "porosim_version"):
        values = {str(r.attrs[key]) for r in results if key in r.attrs}
        if len(values) == 1:
            attrs[key] = values.pop()
    sources = dict.fromkeys(str(r.attrs["source"]) for r in results if "source" in r.attrs)
    if sources:
        attrs["source"] = "; ".join(sources)
    names = [str(r.attrs.get("solver", f"solver{k}")) for k, r in enumerate(results)]
    attrs["solver"] = ",".join(names)
    attrs["effects"] = ",".join(str(r.attrs["effects"]) for r in results if "effects" in r.attrs)
    attrs["wall_time"] = float(sum(float(r.attrs.get("wall_time", 0.0)) for r in results))
    for name, r in zip(names, results):
        attrs.update({f"{name}:{k}": v for k, v in r.attrs.items()})
    ds.attrs = attrs
    return ds
