"""Checking a whole scene before any work: its effects, solvers and their options.

:func:`prepare` is what :class:`~porosim.Scene` and ``porosim run`` call before anything
is packed or simulated; it imports only the solvers that the requested effects need.
"""

from __future__ import annotations

from typing import Any

from .errors import SceneError
from .registry import check_names, effect_providers, solver
from .roles import Solver

__all__ = ["prepare"]


def _choose(effects: tuple[str, ...], given: set[str],
            providers: dict[str, list[str]]) -> dict[str, list[str]]:
    """Per solver name, the requested effects it runs (no solver is imported)."""
    chosen: dict[str, list[str]] = {}
    for effect in effects:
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
    return chosen


def _effects(effects: Any) -> tuple[str, ...]:
    if isinstance(effects, str):
        effects = [effects]
    if effects is None or not isinstance(effects, (list, tuple)) or not all(
            isinstance(e, str) for e in effects):
        known = ", ".join(effect_providers()) or "none installed"
        raise SceneError(f"effects={effects!r} is invalid: must be a list of effect names "
                         f"(or [] for none); available effects: {known}")
    return tuple(dict.fromkeys(effects))


def _split(solvers: dict[str, Any]) -> tuple[dict[str, dict[str, Any]], dict[str, Solver]]:
    options: dict[str, dict[str, Any]] = {}
    built: dict[str, Solver] = {}
    for name, value in solvers.items():
        if isinstance(value, Solver):
            if value.name and value.name != name:
                raise SceneError(f"{name}={value!r} is invalid: it is the solver "
                                 f"{value.name!r}; give it as {value.name}=...")
            built[name] = value
        elif isinstance(value, dict):
            options[name] = value
        else:
            raise SceneError(f"{name}={value!r} is invalid: give a solver's options as a "
                             "dict or a porosim Solver")
    check_names("solvers", options, "Scene got options for solver(s)", SceneError)
    return options, built


def prepare(effects: Any, domain: Any = None, **solvers: Any) -> dict[str, Solver]:
    """Check a whole scene before anything is packed or run, and build its solvers.

    The effects must be provided by installed solvers; each needed solver is built from its
    options (its constructor validates them: unknown keywords, values out of range) and
    asked, by :meth:`Solver.check`, whether it can run those effects on ``domain`` (None:
    not known yet). Raises :class:`~porosim.errors.SceneError` or
    :class:`~porosim.errors.ParameterError`; returns the solvers by name, in run order.
    Only the solvers the effects need are imported.
    """
    effects = _effects(effects)
    options, built = _split(solvers)
    providers = effect_providers()
    for name, given in built.items():
        for effect in type(given).effects:
            providers[effect] = sorted(set(providers.get(effect, [])) | {name})
    runners: dict[str, Solver] = {}
    for name, wanted in _choose(effects, set(options) | set(built), providers).items():
        runner = built[name] if name in built else solver(name, **options.get(name, {}))
        runner.check(tuple(wanted), domain)
        runners[name] = runner
    return runners
