"""Scenes: a packing and the effects asked for; only the solvers those need are run.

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
from .registry import check_names, effect_providers, solver
from .roles import Solver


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

    Parameters
    ----------
    packing : Packing
    effects : list of str
        e.g. ``["flow"]`` or ``["laser", "conduction", "convection", "bonding"]``.
    **solvers : dict or Solver
        Per solver name, its keyword parameters (``lbm={"resolution": 64}``) or a built
        :class:`~porosim.Solver` (``lbm=porosim.solver("lbm", resolution=64)``; a solver
        that is not registered is given this way under its ``name``). A name that is no
        installed solver is an error listing the installed ones, raised here.
    """

    def __init__(self, packing, effects: Any = (), **solvers: Any) -> None:
        if not isinstance(packing, Packing):
            raise SceneError(f"packing={packing!r} is invalid: must be a porosim Packing")
        if isinstance(effects, str):
            effects = [effects]
        self.packing = packing
        self.effects = tuple(dict.fromkeys(effects))
        self.solver_options: dict[str, dict[str, Any]] = {}
        self.solvers: dict[str, Solver] = {}
        for name, value in solvers.items():
            if isinstance(value, Solver):
                if value.name and value.name != name:
                    raise SceneError(f"{name}={value!r} is invalid: it is the solver "
                                     f"{value.name!r}; give it as {value.name}=...")
                self.solvers[name] = value
            elif isinstance(value, dict):
                self.solver_options[name] = value
            else:
                raise SceneError(f"{name}={value!r} is invalid: give a solver's options as a "
                                 "dict or a porosim Solver")
        check_names("solvers", self.solver_options, "Scene got options for solver(s)", SceneError)

    def _providers(self) -> dict[str, list[str]]:
        providers = effect_providers()
        for name, given in self.solvers.items():
            for effect in type(given).effects:
                providers[effect] = sorted(set(providers.get(effect, [])) | {name})
        return providers

    def plan(self) -> Plan:
        """Which solvers will run and for which effects; imports no solver plugin."""
        providers = self._providers()
        given = set(self.solver_options) | set(self.solvers)
        chosen: dict[str, list[str]] = {}
        for effect in self.effects:
            names = providers.get(effect, [])
            if not names:
                known = ", ".join(f"{e} ({'/'.join(s)})" for e, s in providers.items()) or "none"
                raise SceneError(f"no installed solver provides the effect {effect!r}; "
                                 f"available effects (solver): {known}")
            preferred = [n for n in names if n in given]
            if len(names) > 1 and len(preferred) != 1:
                raise SceneError(f"effect {effect!r} is provided by several solvers {names}: "
                                 "choose one by giving its options, e.g. "
                                 f"Scene(..., {names[0]}={{}})")
            chosen.setdefault(preferred[0] if preferred else names[0], []).append(effect)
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
        """Run each needed solver once and merge their Datasets."""
        plan = self.plan()
        if not plan.steps:
            raise SceneError("the scene asks for no effects: give effects=[...]")
        results = []
        for name, effects, options in plan.steps:
            runner = self.solvers[name] if name in self.solvers else solver(name, **options)
            results.append(runner.run(self.packing, effects, progress=progress))
        if len(results) == 1:
            ds = results[0]
        else:
            attrs = {}
            for r in results:
                attrs.update({f"{r.attrs.get('solver')}:{k}": v for k, v in r.attrs.items()})
            import xarray as xr
            ds = xr.merge(results, combine_attrs="drop")
            ds.attrs.update(attrs)
        ds.attrs["scene_effects"] = ",".join(self.effects)
        return ds

    # --- TOML -----------------------------------------------------------------------
    @classmethod
    def from_toml(cls, source: Any) -> "Scene":
        """A scene from a TOML file (or a TOML string); see :mod:`porosim.config`."""
        from .config import load_toml, scene_parts
        packing, effects, options, _ = scene_parts(load_toml(source))
        return cls(packing, effects=effects, **options)
