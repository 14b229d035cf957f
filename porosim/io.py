"""Files: packings and results as netCDF4 (CF conventions), written atomically; ASE interop.

For plugins (docs/plugins.md): :func:`atomic_write` (any file, through a temporary beside
it) and :func:`write_dataset` (netCDF4).

A packing file holds ``positions`` (sphere, xyz) and ``radii`` (sphere) in metres, one
variable ``array_<name>`` per per-sphere array, and in its global attributes the domain and
``info`` as exact JSON, ``porosim_format = "packing"`` and ``porosim_format_version``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _json
from ._atomic import atomic_write
from .domains import Box, Domain
from .errors import FileFormatError, ParameterError

if TYPE_CHECKING:  # xarray is imported where used: ``import porosim`` stays fast
    import xarray as xr

FORMAT_VERSION = 1
ANGSTROM = 1e-10  # m
_ARRAY_PREFIX = "array_"


# --- atomic writing -------------------------------------------------------------------
def write_dataset(ds: xr.Dataset, path: Any) -> Path:
    """Write ``ds`` to ``path`` as netCDF4 atomically: a temporary file in the same folder,
    renamed over the target only once complete, so an interrupted write leaves no half file
    (see :mod:`porosim._atomic`: stale temporaries of dead processes are removed, a failed
    write raises :class:`~porosim.errors.WriteError` naming the path)."""
    return atomic_write(Path(path), lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"))


def _load(path: Any) -> xr.Dataset:
    import xarray as xr
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    try:
        return xr.load_dataset(path, engine="netcdf4")
    except Exception as exc:  # netCDF4 raises OSError, ValueError, RuntimeError ...
        raise FileFormatError(f"{str(path)!r} is not a readable netCDF4 file ({exc})") from exc


def _check_format(ds: xr.Dataset, kind: str, where: str) -> None:
    fmt = ds.attrs.get("porosim_format")
    if fmt is None:
        raise FileFormatError(f"{where} is not a porosim file (no 'porosim_format' attribute)")
    if fmt != kind:
        raise FileFormatError(f"{where} is a porosim {fmt!r} file, not a {kind!r} file")
    raw = ds.attrs.get("porosim_format_version", -1)
    try:
        version = int(raw)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where} has porosim_format_version={raw!r}: must be an integer "
                              f"(this porosim reads versions 1 to {FORMAT_VERSION})") from None
    if not 1 <= version <= FORMAT_VERSION:
        raise FileFormatError(f"{where} has porosim format version {version}; this porosim "
                              f"reads versions 1 to {FORMAT_VERSION}: upgrade porosim")


def _source() -> str:
    from ._version import __version__
    return f"porosim {__version__}"


# --- packings -------------------------------------------------------------------------
def packing_to_dataset(p) -> xr.Dataset:
    n = len(p)
    data = {
        "positions": (("sphere", "xyz"), p.positions.copy(),   # copies: the Dataset is the
                      {"units": "m", "long_name": "sphere centre position"}),   # caller's
        "radii": (("sphere",), p.radii.copy(), {"units": "m", "long_name": "sphere radius"}),
    }
    for name, arr in p.arrays.items():
        if arr.dtype.kind not in "biufUS":
            raise ParameterError(f"array {name!r} has dtype {arr.dtype}: files hold bool, int, "
                                 "float and string arrays")
        dims = ("sphere",) + tuple(f"{name}_dim{k}" for k in range(1, arr.ndim))
        data[_ARRAY_PREFIX + name] = (dims, arr.copy(), {"porosim_array": name,
                                                 "porosim_dtype": arr.dtype.str,
                                                 "long_name": f"per-sphere array {name}"})
    import xarray as xr
    ds = xr.Dataset(data, coords={"sphere": np.arange(n), "xyz": ["x", "y", "z"]})
    ds["sphere"].attrs.update(long_name="sphere index", units="1")
    ds.attrs.update({
        "Conventions": "CF-1.8",
        "title": "porosim sphere packing",
        "source": _source(),
        "porosim_format": "packing",
        "porosim_format_version": FORMAT_VERSION,
        "domain": json.dumps(p.domain.as_dict()),
        "info": _json.dumps(p.info),
    })
    return ds


def domain_from_dict(d: dict[str, Any]) -> Domain:
    """The domain a file describes: :meth:`Domain.from_dict` (its ``@module`` and
    ``@class``), else through the registry by its ``name`` (older files, or a class
    defined in a script that is not importable here but registered by name)."""
    from .registry import domain
    if isinstance(d, dict) and "@module" in d and "@class" in d:
        try:
            return Domain.from_dict(d)
        except ParameterError:
            if "name" not in d:
                raise
    try:
        name, params = d["name"], d["params"]
    except (KeyError, TypeError):
        raise ParameterError(f"not a domain description: {d!r}") from None
    return domain(name, **params)


def packing_from_dataset(ds: xr.Dataset, cls: type, where: str = "dataset"):
    """The packing in ``ds`` as a ``cls`` (:class:`~porosim.Packing`, whose methods call
    this module: it sits below :mod:`porosim.packing` and does not import it)."""
    _check_format(ds, "packing", where)
    try:
        domain = domain_from_dict(json.loads(ds.attrs["domain"]))
        info = _json.loads(ds.attrs["info"])
        arrays = {}
        for var in ds.data_vars:
            if var.startswith(_ARRAY_PREFIX):
                attrs = ds[var].attrs
                arr = ds[var].values
                dtype = np.dtype(attrs.get("porosim_dtype", arr.dtype))
                arrays[attrs.get("porosim_array", var[len(_ARRAY_PREFIX):])] = arr.astype(dtype)
        return cls(ds["positions"].values.astype(np.float64),
                   ds["radii"].values.astype(np.float64), domain, info=info, arrays=arrays)
    except (KeyError, json.JSONDecodeError, TypeError) as exc:
        raise FileFormatError(f"{where} is a damaged porosim packing file ({type(exc).__name__}: {exc})") from exc


def write_packing(p, path: Any) -> Path:
    return write_dataset(packing_to_dataset(p), path)


def read_packing(path: Any, cls: type):
    return packing_from_dataset(_load(path), cls, where=repr(str(path)))


# --- results --------------------------------------------------------------------------
def write_result(ds: xr.Dataset, path: Any) -> Path:
    """Write a solver's Dataset with the porosim result markers, atomically."""
    ds = ds.copy()
    ds.attrs.setdefault("Conventions", "CF-1.8")
    ds.attrs.setdefault("source", _source())
    ds.attrs["porosim_format"] = "result"
    ds.attrs["porosim_format_version"] = FORMAT_VERSION
    return write_dataset(ds, path)


def open_result(path: Any) -> xr.Dataset:
    """Read a result file written by porosim (a scene's or a study's netCDF file)."""
    ds = _load(path)
    _check_format(ds, "result", repr(str(path)))
    return ds


# --- ASE ------------------------------------------------------------------------------
def packing_to_atoms(p, symbol: str = "X"):
    import ase
    lo, hi = p.domain.bounds
    atoms = ase.Atoms(symbols=[symbol] * len(p), positions=(p.positions - lo) / ANGSTROM,
                      cell=np.diag((hi - lo) / ANGSTROM), pbc=p.domain.periodic)
    atoms.set_array("radii", p.radii / ANGSTROM)
    # exact metre values, used by from_atoms while the positions are unchanged
    atoms.set_array("porosim_positions", p.positions.copy())
    atoms.set_array("porosim_radii", p.radii.copy())
    for name, arr in p.arrays.items():
        atoms.set_array(f"porosim_{name}", arr.copy())
    atoms.info["porosim_domain"] = json.dumps(p.domain.as_dict())
    atoms.info["porosim_info"] = _json.dumps(p.info)
    return atoms


def packing_from_atoms(atoms, cls: type, domain: Domain | None = None):
    if domain is None:
        if "porosim_domain" in atoms.info:
            domain = domain_from_dict(json.loads(atoms.info["porosim_domain"]))
        else:
            lengths = atoms.cell.lengths() * ANGSTROM
            if not np.all(lengths > 0):
                raise ParameterError("atoms has no cell: pass domain=... to Packing.from_atoms")
            domain = Box(lengths, periodic=tuple(bool(b) for b in atoms.pbc))
    lo = domain.bounds[0]
    if "radii" not in atoms.arrays:
        raise ParameterError("atoms has no 'radii' array (Å): set atoms.arrays['radii']")
    positions = atoms.positions * ANGSTROM + lo
    radii = atoms.arrays["radii"] * ANGSTROM
    exact_p = atoms.arrays.get("porosim_positions")
    exact_r = atoms.arrays.get("porosim_radii")
    if exact_p is not None and np.allclose(exact_p, positions, rtol=1e-7, atol=1e-7 * np.abs(lo).max(initial=0) + 1e-16):
        positions = exact_p
    if exact_r is not None and np.allclose(exact_r, radii, rtol=1e-7, atol=0):
        radii = exact_r
    info = _json.loads(atoms.info["porosim_info"]) if "porosim_info" in atoms.info else {}
    arrays = {k[len("porosim_"):]: v for k, v in atoms.arrays.items()
              if k.startswith("porosim_") and k not in ("porosim_positions", "porosim_radii")}
    return cls(positions, radii, domain, info=info, arrays=arrays)
