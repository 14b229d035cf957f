"""Files and tables to objects: scene files (TOML) and their tables turned into packings,
radius laws, densities and the parts of a scene.

Layout::

    [packing]                 # either file = "bed.nc", or a packer:
    packer = "grid-compact"
    seed = 0
    [packing.domain]          # name + keywords of porosim.domain
    name = "box"
    lengths = ["1 mm", "1 mm", "1 mm"]
    [packing.radii]           # name + keywords of porosim.distribution, or scipy = "weibull_min", args = [...]
    name = "uniform"
    low = "20 um"
    high = "40 um"
    [packing.params]          # packer keywords; a table with "name" under "density" is a porosim.density
    volume_fraction = 0.3
    [scene]
    effects = ["flow"]
    [lbm]                     # options of each solver, by its name
    resolution = 48
    [output]
    folder = "porosim-output"
    formats = ["vtp", "vti"]  # besides netCDF: the packing for ParaView (with per-sphere
                              # results), and whatever the scene's solvers write (Solver.writers)

Quantities may be written as strings with a unit of :mod:`porosim.units`: ``"20 um"``.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from pathlib import Path
from typing import Any

from . import units
from .domains import Domain
from .errors import SceneError
from .packing import Packing
from .validate import check_seed
from .registry import check_names, density, distribution, domain, load, packer

RESERVED = frozenset({"packing", "scene", "output", "_base", "title", "description",
                      "reference", "variants"})
"""Top-level tables of a scene file that are not solver options."""


def load_toml(source: Any) -> dict[str, Any]:
    """Parse ``source`` into a dict, remembering its folder. A :class:`~pathlib.Path`, or a
    string of one line without ``=``, is a file name (a missing file is a SceneError
    naming it); any other string is TOML text."""
    is_file = isinstance(source, Path) or (isinstance(source, str) and "\n" not in source
                                           and "=" not in source)
    try:
        if is_file:
            path = Path(source)
            if not path.is_file():
                why = "it is a folder" if path.is_dir() else "no such file"
                hint = "" if path.suffix == ".toml" else " (scene files end in .toml)"
                raise SceneError(f"scene file {str(path)!r} cannot be read: {why}{hint}")
            config = tomllib.loads(path.read_text())
            config.setdefault("_base", str(path.parent))
        else:
            config = tomllib.loads(str(source))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene TOML{f' {str(source)!r}' if is_file else ''} is malformed: {exc}") from exc
    return json.loads(json.dumps(config, default=str))

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\W\d]\w*)\s*$")
_MICRO = ("\u00b5", "\u03bc")  # the micro sign and the Greek small letter mu


def _accepted(dimension: str | None) -> str:
    dims = [dimension] if dimension else list(units.DIMENSIONS)
    return "; ".join(f"{d}: {', '.join(units.DIMENSIONS[d])}" for d in dims)


def quantity(value: Any, dimension: str | None = None, where: str = "value") -> Any:
    """``"20 um"`` -> 2e-05 (``"20 µm"`` too); other values unchanged (lists and tables
    recursively). A number with a unit porosim does not know, or - when ``dimension`` is
    given (a key of :data:`porosim.units.DIMENSIONS`) - with a unit of another dimension
    (``"1 ms"`` for a length), is a :class:`~porosim.errors.SceneError` that lists the
    accepted units."""
    if isinstance(value, str):
        m = _QUANTITY.match(value)
        if not m:
            return value
        unit = m.group(2)
        if unit[0] in _MICRO:
            unit = "u" + unit[1:]
        got = units.dimension_of(unit)
        if got is None:
            raise SceneError(f"{where}={value!r} is invalid: unknown unit {m.group(2)!r}; "
                             f"accepted units: {_accepted(dimension)}")
        if dimension is not None and got != dimension:
            raise SceneError(f"{where}={value!r} is invalid: {m.group(2)!r} is a unit of "
                             f"{got}, and {where} is a {dimension}; accepted units: "
                             f"{_accepted(dimension)}")
        return float(m.group(1)) * getattr(units, unit)
    if isinstance(value, list):
        return [quantity(v, dimension, where) for v in value]
    if isinstance(value, dict):
        return {k: quantity(v, dimension, f"{where}.{k}") for k, v in value.items()}
    return value


def _table_quantities(table: dict[str, Any], what: str, dimensions: dict[str, str]) -> dict[str, Any]:
    """``table`` with quantities converted; keys in ``dimensions`` checked for their dimension."""
    return {k: quantity(v, dimensions.get(k), f"[{what}] {k}") for k, v in table.items()}


def _named(table: dict[str, Any], what: str, dimension: str | None = None) -> tuple[str, dict[str, Any]]:
    """``(name, keywords)`` of a table; every quantity in it must be a ``dimension``."""
    if not isinstance(table, dict):
        raise SceneError(f"[{what}] must be a table, got {table!r}")
    table = {k: quantity(v, dimension, f"[{what}] {k}") for k, v in table.items()}
    if "name" not in table:
        raise SceneError(f"[{what}] needs a 'name'")
    return table.pop("name"), table


def build_radii(table: dict[str, Any]):
    """The radius law of a ``[packing.radii]`` table (every quantity in it is a length)."""
    if not isinstance(table, dict):
        raise SceneError(f"[packing.radii] must be a table, got {table!r}")
    table = dict(quantity(table, "length", "[packing.radii]"))
    if "scipy" in table:
        import scipy.stats
        law_name = table.pop("scipy")
        args = table.pop("args", [])
        low, high = table.pop("low", None), table.pop("high", None)
        law = getattr(scipy.stats, law_name, None)
        if law is None:
            raise SceneError(f"[packing.radii] scipy = {law_name!r} is not a scipy.stats distribution")
        return distribution(law(*args, **table), low=low, high=high)
    name, params = _named(table, "packing.radii")
    return distribution(name, **params)


@dataclasses.dataclass(frozen=True)
class PackingRecipe:
    """A scene's ``[packing]`` table made into checked objects, before any work: a file's
    packing (already read; it is cheap) or a packer, its domain, radius law and seed."""

    domain: Domain
    packed: Packing | None = None
    packer: Any = None
    radii: Any = None
    seed: Any = None

    def build(self, progress: bool = False) -> Packing:
        if self.packed is not None:
            return self.packed
        return self.packer.pack(self.domain, self.radii, seed=self.seed, progress=progress)


def packing_recipe(section: dict[str, Any], base: Path) -> PackingRecipe:
    """Check a ``[packing]`` table (packer name and keywords, domain, radius law, seed)
    and return what :meth:`PackingRecipe.build` packs; nothing is packed here."""
    if not isinstance(section, dict):
        raise SceneError(f"[packing] must be a table, got {section!r}")
    if "file" in section:
        path = Path(section["file"])
        packed = Packing.read(path if path.is_absolute() else base / path)
        return PackingRecipe(domain=packed.domain, packed=packed)
    if "packer" not in section:
        raise SceneError("[packing] needs either file = '...' or packer = '...'")
    dom_name, dom_params = _named(section.get("domain", {"name": "box"}), "packing.domain",
                                  "length")
    params = dict(section.get("params", {}))
    cls = load("packers", section["packer"]) if isinstance(section["packer"], str) else None
    params = _table_quantities(params, "packing.params", getattr(cls, "quantities", {}))
    if isinstance(section.get("params", {}).get("density"), dict):
        name, dparams = _named(section["params"]["density"], "packing.params.density", "length")
        params["density"] = density(name, **dparams)
    if "radii" not in section:
        raise SceneError("[packing] needs a [packing.radii] table")
    law = build_radii(section["radii"])
    made = packer(section["packer"], **params)
    return PackingRecipe(domain=domain(dom_name, **dom_params), packer=made, radii=law,
                         seed=check_seed("[packing] seed", section.get("seed")))


def build_packing(section: dict[str, Any], base: Path, progress: bool = False):
    """The packing a scene's ``[packing]`` table describes (read or packed)."""
    return packing_recipe(section, base).build(progress)


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` with the tables of ``override`` merged in recursively (override wins)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def expand_variants(config: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The cases of a scene file: one, or one per ``[[variants]]`` table (each has a
    ``label`` and overrides any table of the file, e.g. ``[variants.packing.params]``)."""
    variants = config.get("variants")
    base = {k: v for k, v in config.items() if k != "variants"}
    if not variants:
        return [(str(config.get("title", "scene")), base)]
    out = []
    for k, variant in enumerate(variants):
        variant = dict(variant)
        label = str(variant.pop("label", f"variant {k}"))
        out.append((label, merge(base, variant)))
    labels = [label for label, _ in out]
    if len(set(labels)) != len(labels):
        raise SceneError(f"variant labels must be unique, got {labels}")
    return out


def solver_options(config: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The solver tables of a parsed scene file (``[lbm]`` ...), quantities converted.

    A table that names no installed solver is an error listing the installed ones.
    """
    tables = {k: v for k, v in config.items() if k not in RESERVED and isinstance(v, dict)}
    check_names("solvers", tables, "the scene file has option table(s)", SceneError)
    return {k: _table_quantities(v, k, {}) for k, v in tables.items()}


def _check_dimensions(config: dict[str, Any], runners: dict[str, Any]) -> None:
    """The solver options written with a unit, checked against the dimensions that the
    needed solvers declare (``Solver.quantities``; solvers no effect needs stay unimported)."""
    for name, runner in runners.items():
        table = config.get(name)
        if isinstance(table, dict):
            _table_quantities(table, name, getattr(runner, "quantities", {}))


def check_case(config: dict[str, Any]):
    """Check a whole parsed scene before any work - the ``[packing]`` table (packer name and
    keywords, domain, radius law, seed), the effects, every solver table's options (values,
    and their fit to the effects and the domain), the ``[output]`` table - and return
    ``(recipe, effects, solver options)``. Raises :class:`~porosim.errors.SceneError` or
    ``ParameterError``."""
    return _checked(config)[:3]


def _checked(config: dict[str, Any]):
    """:func:`check_case`'s parts and the ``[output]`` writers (:func:`output_writers`)."""
    from .preflight import prepare
    base = Path(config.get("_base", "."))
    if "packing" not in config:
        raise SceneError("a scene file needs a [packing] table")
    options = solver_options(config)
    scene = config.get("scene", {})
    effects = scene.get("effects", []) if isinstance(scene, dict) else scene
    recipe = packing_recipe(config["packing"], base)
    runners = prepare(effects, recipe.domain, **options)
    _check_dimensions(config, runners)
    return recipe, effects, options, output_writers(config.get("output", {}), runners)


#: the ``[output] formats`` the core writes itself: the packing as VTK PolyData
CORE_FORMATS = ("vtp",)


def output_writers(output: Any, runners: dict[str, Any]) -> dict[str, Any]:
    """The ``[output]`` table checked: keys ``folder`` (a string) and ``formats`` (a list
    of ``CORE_FORMATS`` and of the formats the scene's solvers write,
    ``Solver.writers``). Returns the writer of each format (None: the core's). Raises
    :class:`~porosim.errors.SceneError` naming what is wrong and what is allowed."""
    if not isinstance(output, dict):
        raise SceneError(f"[output] must be a table with keys folder and formats, got {output!r}")
    unknown = sorted(set(output) - {"folder", "formats"})
    if unknown:
        raise SceneError(f"[output] has unknown key(s) {', '.join(unknown)}: allowed are folder "
                         "and formats")
    if "folder" in output and not (isinstance(output["folder"], str) and output["folder"]):
        raise SceneError(f"[output] folder = {output['folder']!r} is invalid: must be a "
                         "non-empty string")
    offered: dict[str, Any] = dict.fromkeys(CORE_FORMATS)
    for runner in runners.values():
        for fmt, writer in type(runner).writers.items():
            offered.setdefault(fmt, writer)
    formats = output.get("formats", [])
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise SceneError(f"[output] formats = {formats!r} is invalid: must be a list of "
                         f"format names ({', '.join(offered)})")
    missing = [f for f in formats if f not in offered]
    if missing:
        raise SceneError(f"[output] formats: {', '.join(map(repr, missing))} cannot be written "
                         f"by this scene: its formats are {', '.join(offered)} (the solvers' "
                         "formats come with the effects that run them)")
    return {f: offered[f] for f in formats}


def scene_parts(config: dict[str, Any], progress: bool = False):
    """``(packing, effects, solver options, output writers)`` of a parsed scene file (the
    writers of ``[output] formats``, by format: :func:`output_writers`); the whole scene
    is checked (:func:`check_case`) before the packing is read or packed."""
    recipe, effects, options, writers = _checked(config)
    return recipe.build(progress), effects, options, writers
