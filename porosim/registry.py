"""The plugin registry: one table for built-ins, entry points and run-time registrations.

Entry-point groups are ``porosim.<group>`` for the groups in :data:`GROUPS`; solvers
also list each effect they provide in ``porosim.effects`` (name = effect, value = the
same object reference as the solver's), so a scene can choose solvers without importing
them. Listing names never imports a plugin; a plugin is imported when it is first used.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import warnings
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from .errors import ParameterError, PluginError, UnknownNameError


class PluginNameWarning(UserWarning):
    """Two installed distributions register the same plugin name in one group."""


GROUPS = ("packers", "domains", "distributions", "densities", "solvers")
_SINGULAR = {"packers": "packer", "domains": "domain", "distributions": "distribution",
             "densities": "density", "solvers": "solver"}

BUILTINS: dict[str, dict[str, str]] = {
    "packers": {},
    "domains": {"box": "porosim.domains:Box"},
    "distributions": {n: f"porosim.distributions:{n}" for n in
                      ("uniform", "normal", "lognormal", "weibull", "gamma", "exponential", "constant")},
    "densities": {"uniform": "porosim.densities:uniform", "normal": "porosim.densities:normal",
                  "exponential": "porosim.densities:exponential", "product": "porosim.densities:product",
                  "callable": "porosim.densities:from_callable"},
    "solvers": {},
}
_runtime: dict[str, dict[str, Any]] = {g: {} for g in GROUPS}
_loaded: dict[tuple[str, str], Any] = {}


def _check_group(group: str) -> str:
    if group not in GROUPS:
        raise ParameterError(f"group={group!r} is invalid: must be one of {', '.join(GROUPS)}")
    return group


def _dist_name(ep: EntryPoint) -> str:
    return ep.dist.name if ep.dist is not None else "unknown distribution"


@functools.lru_cache(maxsize=None)
def _entry_points(group: str) -> dict[str, EntryPoint]:
    """Entry points of ``porosim.<group>`` by name (read once; nothing is imported).

    A name that two distributions register (or that shadows a built-in) is a
    :class:`PluginNameWarning` naming both; the first one found is kept (a built-in
    always wins).
    """
    out: dict[str, EntryPoint] = {}
    for ep in entry_points(group=f"porosim.{group}"):
        if ep.name in BUILTINS[group]:
            warnings.warn(f"porosim.{group} entry point {ep.name!r} of distribution "
                          f"{_dist_name(ep)!r} has the name of a built-in of porosim; "
                          "the built-in is used", PluginNameWarning, stacklevel=2)
            continue
        first = out.get(ep.name)
        if first is None:
            out[ep.name] = ep
        elif _dist_name(first) != _dist_name(ep) or first.value != ep.value:
            warnings.warn(f"porosim.{group} entry point {ep.name!r} is registered by two "
                          f"distributions, {_dist_name(first)!r} ({first.value}) and "
                          f"{_dist_name(ep)!r} ({ep.value}); using {_dist_name(first)!r}: "
                          "uninstall one of them", PluginNameWarning, stacklevel=2)
    return out


def refresh() -> None:
    """Forget the cached entry points (after installing a plugin in a running session)."""
    _entry_points.cache_clear()
    _effect_entry_points.cache_clear()
    _loaded.clear()


def available(group: str) -> list[str]:
    """Sorted names in ``group`` ("packers", "domains", "distributions", "densities", "solvers")."""
    _check_group(group)
    return sorted(set(BUILTINS[group]) | set(_entry_points(group)) | set(_runtime[group]))


def provider(group: str, name: str) -> str:
    """The distribution that provides ``name`` in ``group`` (for ``porosim plugins``)."""
    _check_group(group)
    if name in _runtime[group]:
        return "registered at run time"
    if name in BUILTINS[group]:
        return "porosim (built-in)"
    ep = _entry_points(group).get(name)
    if ep is None:
        raise _unknown(group, name)
    return _dist_name(ep)


def register(group: str, name: str, obj: Any) -> None:
    """Add ``obj`` (a class, a factory or a ``"module:attr"`` string) as ``name`` in ``group``."""
    _check_group(group)
    if not isinstance(name, str) or not name:
        raise ParameterError(f"name={name!r} is invalid: must be a non-empty string")
    _runtime[group][name] = obj
    _loaded.pop((group, name), None)


def unregister(group: str, name: str) -> None:
    """Remove a run-time registration (built-ins and entry points stay)."""
    _runtime[_check_group(group)].pop(name, None)
    _loaded.pop((group, name), None)


def _import_string(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split(".") if attr else []:
        obj = getattr(obj, part)
    return obj


def _unknown(group: str, name: Any) -> UnknownNameError:
    known = ", ".join(available(group)) or "(none installed)"
    return UnknownNameError(
        f"unknown {_SINGULAR[group]} {name!r}; known {group}: {known}. "
        "More come as plugins: pip install a porosim plugin distribution (see docs/plugins.md)")


def load(group: str, name: str) -> Any:
    """The object registered as ``name`` in ``group``, importing its plugin if needed."""
    _check_group(group)
    key = (group, name)
    if key in _loaded:
        return _loaded[key]
    if name in _runtime[group]:
        obj = _runtime[group][name]
        source = "registered at run time"
        ref = obj if isinstance(obj, str) else None
    elif name in BUILTINS[group]:
        obj, ref, source = None, BUILTINS[group][name], "porosim"
    elif name in _entry_points(group):
        ep = _entry_points(group)[name]
        obj, ref = None, ep.value
        source = _dist_name(ep)
    else:
        raise _unknown(group, name)
    if ref is not None:
        try:
            obj = _import_string(ref)
        except Exception as exc:
            raise PluginError(
                f"{_SINGULAR[group]} {name!r} (entry point porosim.{group}: {name} = {ref}, "
                f"from distribution {source!r}) failed to import: {type(exc).__name__}: {exc}") from exc
    _loaded[key] = obj
    return obj


def _construct(group: str, name: str, factory: Any, params: dict[str, Any]) -> Any:
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None and not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        accepted = [k for k, p in sig.parameters.items() if k != "self"
                    and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        unknown = [k for k in params if k not in accepted]
        if unknown:
            raise ParameterError(f"{_SINGULAR[group]} {name!r} has no parameter "
                                 f"{', '.join(map(repr, unknown))}; its parameters are: "
                                 f"{', '.join(accepted) or '(none)'}")
        missing = [k for k, p in sig.parameters.items() if k != "self" and p.default is p.empty
                   and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and k not in params]
        if missing:
            raise ParameterError(f"{_SINGULAR[group]} {name!r} needs parameter(s) "
                                 f"{', '.join(map(repr, missing))}")
    return factory(**params)


def _make(group: str, name_or_obj: Any, params: dict[str, Any], base: type):
    if isinstance(name_or_obj, base):
        if params:
            raise ParameterError(f"parameters {sorted(params)} given with an already built "
                                 f"{_SINGULAR[group]} {name_or_obj!r}")
        return name_or_obj
    if inspect.isclass(name_or_obj) and issubclass(name_or_obj, base):
        return _construct(group, name_or_obj.__name__, name_or_obj, params)
    if not isinstance(name_or_obj, str):
        raise ParameterError(f"{_SINGULAR[group]}={name_or_obj!r} is invalid: must be a name "
                             f"(one of {', '.join(available(group))}) or a {base.__name__}")
    return _construct(group, name_or_obj, load(group, name_or_obj), params)


def check_names(group: str, names: Any, what: str, error: type = UnknownNameError) -> None:
    """Raise ``error`` listing the installed names if any of ``names`` is not in ``group``
    (nothing is imported); ``what`` says where the names were given."""
    known = set(available(group))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise error(
            f"{what} {', '.join(map(repr, unknown))}: no installed {_SINGULAR[group]} has "
            f"that name (misspelt?); installed {group}: {', '.join(sorted(known)) or '(none)'}")


def _keywords_only(group: str, name: Any, args: tuple) -> None:
    """Refuse positional parameters (``distribution("uniform", 2e-5, 4e-5)``), naming the
    keywords the plugin takes."""
    if not args:
        return
    accepted = ""
    if isinstance(name, str):
        try:
            sig = inspect.signature(load(group, name))
            accepted = ", ".join(k for k, p in sig.parameters.items() if k != "self"
                                 and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
        except (PluginError, TypeError, ValueError):
            pass
    got = ", ".join(map(repr, args))
    raise ParameterError(f"{_SINGULAR[group]}({name!r}, {got}) is invalid: parameters are "
                         f"keywords, e.g. {_SINGULAR[group]}({name!r}, "
                         f"{accepted.split(', ')[0] if accepted else 'name'}=...)"
                         + (f"; {name!r} takes {accepted}" if accepted else ""))


def packer(name: Any, *args: Any, **params: Any):
    """A packer by name, e.g. ``porosim.packer("rsa", volume_fraction=0.2)``."""
    from .roles import Packer
    _keywords_only("packers", name, args)
    return _make("packers", name, params, Packer)


def domain(name: Any, *args: Any, **params: Any):
    """A domain by name, e.g. ``porosim.domain("box", lengths=(1e-3,) * 3)``."""
    from .domains import Domain
    _keywords_only("domains", name, args)
    return _make("domains", name, params, Domain)


def solver(name: Any, *args: Any, **params: Any):
    """A solver by name, e.g. ``porosim.solver("lbm", resolution=64)``."""
    from .roles import Solver
    _keywords_only("solvers", name, args)
    return _make("solvers", name, params, Solver)


def distribution(name_or_law: Any, *args: Any, **params: Any):
    """A radius law: a name (``"uniform"``, ...), a frozen scipy.stats law (keywords
    ``low``/``high`` truncate it) or a :class:`RadiusDistribution`. Parameters are keywords:
    ``distribution("uniform", low=20e-6, high=40e-6)``."""
    from .distributions import RadiusDistribution, is_frozen_law
    _keywords_only("distributions", name_or_law if isinstance(name_or_law, str)
                   else type(name_or_law).__name__, args) if args else None
    if is_frozen_law(name_or_law):
        bad = set(params) - {"low", "high"}
        if bad:
            raise ParameterError(f"a frozen scipy.stats law takes only low and high, not {sorted(bad)}")
        return RadiusDistribution(name_or_law, **params)
    return _make("distributions", name_or_law, params, RadiusDistribution)


def density(name: Any = "uniform", *args: Any, **params: Any):
    """A centre density by name (``"uniform"``, ``"normal"``, ``"exponential"``,
    ``"product"``, ``"callable"``), or a vectorised callable."""
    from .densities import SpatialDensity, from_callable
    _keywords_only("densities", name, args)
    if callable(name) and not isinstance(name, (str, type, SpatialDensity)):
        return from_callable(name)
    return _make("densities", name, params, SpatialDensity)


# --- effects -> solvers, without importing any solver ---------------------------------
@functools.lru_cache(maxsize=None)
def _effect_entry_points() -> tuple[EntryPoint, ...]:
    return tuple(entry_points(group="porosim.effects"))


def effect_providers() -> dict[str, list[str]]:
    """For each known effect, the solver names that provide it (no plugin is imported
    for entry-point solvers; run-time solvers are asked for their ``effects``)."""
    by_ref = {ep.value: name for name, ep in _entry_points("solvers").items()}
    out: dict[str, list[str]] = {}
    for ep in _effect_entry_points():
        solver_name = by_ref.get(ep.value)
        if solver_name is not None:
            out.setdefault(ep.name, []).append(solver_name)
    for name, obj in _runtime["solvers"].items():
        cls = _import_string(obj) if isinstance(obj, str) else obj
        for effect in getattr(cls, "effects", {}):
            out.setdefault(effect, []).append(name)
    return {k: sorted(set(v)) for k, v in sorted(out.items())}
