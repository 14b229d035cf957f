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

Quantities may be written as strings with a unit of :mod:`porosim.units`: ``"20 um"``.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

from . import units
from .errors import SceneError
from .packing import Packing
from .registry import check_names, density, distribution, domain, packer

RESERVED = frozenset({"packing", "scene", "output", "_base", "title", "description",
                      "reference", "variants"})
"""Top-level tables of a scene file that are not solver options."""


def load_toml(source: Any) -> dict[str, Any]:
    """Parse ``source`` (a path or TOML text) into a dict, remembering its folder."""
    path = Path(source) if not (isinstance(source, str) and "\n" in source) else None
    try:
        if path is not None and path.exists():
            config = tomllib.loads(path.read_text())
            config.setdefault("_base", str(path.parent))
        elif path is not None and str(source).endswith(".toml"):
            raise SceneError(f"no such scene file: {str(source)!r}")
        else:
            config = tomllib.loads(str(source))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene TOML is malformed: {exc}") from exc
    return json.loads(json.dumps(config, default=str))

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z_]+)\s*$")


def quantity(value: Any) -> Any:
    """``"20 um"`` -> 2e-05; other values unchanged (lists and tables recursively)."""
    if isinstance(value, str):
        m = _QUANTITY.match(value)
        if m and hasattr(units, m.group(2)) and not m.group(2).startswith("_"):
            return float(m.group(1)) * getattr(units, m.group(2))
        return value
    if isinstance(value, list):
        return [quantity(v) for v in value]
    if isinstance(value, dict):
        return {k: quantity(v) for k, v in value.items()}
    return value


def _named(table: dict[str, Any], what: str) -> tuple[str, dict[str, Any]]:
    table = dict(quantity(table))
    if "name" not in table:
        raise SceneError(f"[{what}] needs a 'name'")
    return table.pop("name"), table


def build_radii(table: dict[str, Any]):
    table = dict(quantity(table))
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


def build_packing(section: dict[str, Any], base: Path, progress: bool = False):
    """The packing a scene's ``[packing]`` table describes (read or packed)."""
    if "file" in section:
        path = Path(section["file"])
        return Packing.read(path if path.is_absolute() else base / path)
    if "packer" not in section:
        raise SceneError("[packing] needs either file = '...' or packer = '...'")
    dom_name, dom_params = _named(section.get("domain", {"name": "box"}), "packing.domain")
    params = quantity(dict(section.get("params", {})))
    if isinstance(params.get("density"), dict):
        name, dparams = _named(params["density"], "packing.params.density")
        params["density"] = density(name, **dparams)
    if "radii" not in section:
        raise SceneError("[packing] needs a [packing.radii] table")
    return packer(section["packer"], **params).pack(
        domain(dom_name, **dom_params), build_radii(section["radii"]),
        seed=section.get("seed"), progress=progress)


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
    options = {k: quantity(v) for k, v in config.items()
               if k not in RESERVED and isinstance(v, dict)}
    check_names("solvers", options, "the scene file has option table(s)", SceneError)
    return options


def scene_parts(config: dict[str, Any], progress: bool = False):
    """``(packing, effects, solver options, output table)`` of a parsed scene file; the
    solver tables are checked before the packing is read or packed."""
    base = Path(config.get("_base", "."))
    if "packing" not in config:
        raise SceneError("a scene file needs a [packing] table")
    options = solver_options(config)
    effects = config.get("scene", {}).get("effects", [])
    packing = build_packing(config["packing"], base, progress)
    return packing, effects, options, config.get("output", {})
