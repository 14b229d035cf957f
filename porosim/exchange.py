"""Files other tools open: the format of a packing file is chosen by its suffix.

=============  ===========================================================================
suffix         format
=============  ===========================================================================
``.nc``        netCDF4, porosim's own (exact round trip; :mod:`porosim.io`)
``.vtp``       VTK XML PolyData for ParaView: one vertex per sphere, point data ``radius``
               and ``diameter`` (m) for the Glyph filter, every numeric per-sphere array
``.xyz``       extended XYZ for OVITO and ASE (Å, as ASE and OVITO expect), column
``.extxyz``    ``radius`` (OVITO's Radius property), ``Lattice`` and ``pbc`` from the domain
``.data``      LAMMPS data file, ``atom_style sphere`` (``units si``: m, kg/m3), for DEM in
``.lmp``       LAMMPS or LIGGGHTS (``read_data``)
``.csv``       text table ``x,y,z,radius`` (m), the domain in a ``#`` comment line
``.npy``       NumPy array (N, 4): ``x, y, z, radius`` (m)
=============  ===========================================================================

Every format reads back into a :class:`~porosim.Packing` (``Packing.read``); those that do
not store the domain (``.npy``, foreign ``.csv``, LAMMPS files from elsewhere) take
``domain=``. Any other suffix is refused with the list above.
"""

from __future__ import annotations

import io as _io
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FileFormatError, ParameterError

ANGSTROM = 1e-10  # m

FORMATS = {
    ".nc": "netcdf", ".vtp": "vtp", ".xyz": "extxyz", ".extxyz": "extxyz",
    ".data": "lammps-data", ".lmp": "lammps-data", ".csv": "csv", ".npy": "npy",
}


def format_of(path: Any, format: str | None = None) -> str:
    """The format name for ``path`` (by suffix) or the explicit ``format``."""
    names = sorted(set(FORMATS.values()))
    if format is not None:
        if format not in names:
            raise ParameterError(f"format={format!r} is invalid: must be one of {', '.join(names)}")
        return format
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        known = ", ".join(f"{s} ({f})" for s, f in FORMATS.items())
        what = f"{suffix!r} packing files" if suffix else "packing files without a suffix"
        raise FileFormatError(f"{str(path)!r}: porosim does not write or read {what}; "
                              f"known suffixes: {known} (or pass format=...)")
    return FORMATS[suffix]


def _atomic_write(path: Path, data: bytes) -> Path:
    from ._atomic import atomic_write
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write(p, path: Any, format: str | None = None, **options) -> Path:
    """Write packing ``p`` to ``path`` in the format of its suffix (see the module table)."""
    fmt = format_of(path, format)
    path = Path(path)
    if fmt == "netcdf":
        from .io import write_packing
        if options:
            raise ParameterError(f"{next(iter(options))}= is invalid for the netcdf format: it takes no options")
        return write_packing(p, path)
    allowed = {"lammps-data": {"density"}}.get(fmt, set())
    for key in options:
        if key not in allowed:
            raise ParameterError(f"{key}={options[key]!r} is invalid for the {fmt} format: "
                                 f"it takes {', '.join(sorted(allowed)) or 'no options'}")
    writer = {"vtp": vtp_bytes, "extxyz": extxyz_bytes, "lammps-data": lammps_bytes,
              "csv": csv_bytes, "npy": npy_bytes}[fmt]
    return _atomic_write(path, writer(p, **options))


def read(path: Any, cls: type, format: str | None = None, domain=None):
    """Read a ``cls`` (:class:`~porosim.Packing`, which calls this module: it does not import
    it back) from ``path`` (format by suffix); ``domain`` for files that lack one."""
    fmt = format_of(path, format)
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {str(path)!r}")
    if fmt == "netcdf":
        from .io import read_packing
        q = read_packing(path, cls)
        return q if domain is None else cls(q.positions, q.radii, domain, info=q.info, arrays=q.arrays)
    reader = {"vtp": read_vtp, "extxyz": read_extxyz, "lammps-data": read_lammps,
              "csv": read_csv, "npy": read_npy}[fmt]
    try:
        return reader(path, domain, cls)
    except (FileFormatError, ParameterError, FileNotFoundError):
        raise
    except Exception as exc:
        raise FileFormatError(f"{str(path)!r} is not a readable {fmt} packing file "
                              f"({type(exc).__name__}: {exc})") from exc


def _need_domain(domain, path, fmt):
    from .domains import Domain
    if domain is None:
        raise ParameterError(f"domain=None is invalid for {str(path)!r}: a {fmt} file from "
                             "elsewhere holds no domain; pass domain=porosim.domain(...)")
    if not isinstance(domain, Domain):
        raise ParameterError(f"domain={domain!r} is invalid: must be a porosim Domain")
    return domain


def from_array(data: Any, domain, cls: type, *, info: dict | None = None):
    """A ``cls`` from a plain (N, 4) array of ``x, y, z, radius`` (m) in ``domain``
    (what :meth:`Packing.from_array` calls)."""
    arr = np.asarray(data, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ParameterError(f"data has shape {arr.shape}: must be (N, 4) columns x, y, z, radius (m)")
    return cls(arr[:, :3], arr[:, 3], _need_domain(domain, "the array", "plain array"), info=info)


# --- VTK XML PolyData -------------------------------------------------------------------
_VTK_TYPES = {"f8": "Float64", "f4": "Float32", "i8": "Int64", "i4": "Int32", "i2": "Int16",
              "i1": "Int8", "u8": "UInt64", "u4": "UInt32", "u2": "UInt16", "u1": "UInt8"}
_NP_TYPES = {v: k for k, v in _VTK_TYPES.items()}


def _vtk_array(name: str, arr: np.ndarray):
    arr = np.asarray(arr)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    arr = np.ascontiguousarray(arr.astype(arr.dtype.newbyteorder("<")))
    key = arr.dtype.str[1:]
    if key not in _VTK_TYPES:
        return None
    ncomp = 1 if arr.ndim == 1 else int(np.prod(arr.shape[1:]))
    return name, _VTK_TYPES[key], ncomp, arr


def vtp_bytes(p) -> bytes:
    """VTK XML PolyData (raw appended data, little endian): points, one vertex cell per
    sphere, point data ``radius`` and ``diameter`` (m) and the numeric per-sphere arrays;
    field data ``porosim_domain`` and ``porosim_info`` (JSON as UInt8 text)."""
    from . import _json
    n = len(p)
    point = [_vtk_array("radius", p.radii), _vtk_array("diameter", 2 * p.radii)]
    point += [a for a in (_vtk_array(k, v) for k, v in p.arrays.items()) if a is not None]
    field = [_vtk_array("porosim_domain", np.frombuffer(json.dumps(p.domain.as_dict()).encode(), np.uint8)),
             _vtk_array("porosim_info", np.frombuffer(_json.dumps(p.info).encode(), np.uint8))]
    points = _vtk_array("Points", p.positions)
    conn = _vtk_array("connectivity", np.arange(n, dtype=np.int64))
    offs = _vtk_array("offsets", np.arange(1, n + 1, dtype=np.int64))
    blobs, offset = [], 0

    def tag(a, tuples=False):
        nonlocal offset
        name, vtype, ncomp, arr = a
        raw = arr.tobytes()
        blobs.append(np.uint64(len(raw)).tobytes() + raw)
        extra = f' NumberOfTuples="{len(arr)}"' if tuples else ""
        t = (f'<DataArray type="{vtype}" Name="{name}" NumberOfComponents="{ncomp}"{extra} '
             f'format="appended" offset="{offset}"/>')
        offset += 8 + len(raw)
        return t

    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             "<PolyData>", "<FieldData>", *(tag(a, tuples=True) for a in field), "</FieldData>",
             f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
             'NumberOfStrips="0" NumberOfPolys="0">',
             '<PointData Scalars="radius">', *(tag(a) for a in point), "</PointData>",
             "<Points>", tag(points), "</Points>",
             "<Verts>", tag(conn), tag(offs), "</Verts>",
             "</Piece>", "</PolyData>", '<AppendedData encoding="raw">']
    head = ("\n".join(lines) + "\n_").encode()
    return head + b"".join(blobs) + b"\n</AppendedData>\n</VTKFile>\n"


def _parse_vtp(data: bytes) -> tuple[ET.Element, dict[str, np.ndarray]]:
    marker = b'<AppendedData encoding="raw">'
    at = data.find(marker)
    if at < 0:
        raise FileFormatError("not a VTK XML file with raw appended data (as porosim writes)")
    start = data.index(b"_", at + len(marker)) + 1
    root = ET.fromstring(data[:at].decode() + "</VTKFile>")
    if root.get("type") != "PolyData" or root.get("header_type") != "UInt64":
        raise FileFormatError("not a VTK PolyData file with UInt64 headers")
    arrays = {}
    for el in root.iter("DataArray"):
        off = start + int(el.get("offset"))
        size = int(np.frombuffer(data[off:off + 8], "<u8")[0])
        arr = np.frombuffer(data[off + 8:off + 8 + size], "<" + _NP_TYPES[el.get("type")]).copy()
        ncomp = int(el.get("NumberOfComponents", "1"))
        arrays[el.get("Name")] = arr.reshape(-1, ncomp) if ncomp > 1 else arr
    return root, arrays


def read_vtp(path: Path, domain, cls: type):
    """Read a ``.vtp`` written by :func:`vtp_bytes` (or any with radius point data)."""
    from . import _json
    from .domains import Domain
    root, arrays = _parse_vtp(path.read_bytes())
    info = {}
    if "porosim_info" in arrays:
        info = _json.loads(arrays.pop("porosim_info").tobytes().decode())
    if domain is None and "porosim_domain" in arrays:
        domain = Domain.from_dict(json.loads(arrays["porosim_domain"].tobytes().decode()))
    arrays.pop("porosim_domain", None)
    domain = _need_domain(domain, path, "vtp")
    if "radius" in arrays:
        radii = arrays.pop("radius")
    elif "diameter" in arrays:
        radii = arrays["diameter"] / 2
    else:
        raise FileFormatError(f"{str(path)!r} has no 'radius' or 'diameter' point data")
    arrays.pop("diameter", None)
    positions = arrays.pop("Points")
    for k in ("connectivity", "offsets"):
        arrays.pop(k, None)
    per_sphere = {k: v for k, v in arrays.items() if len(v) == len(radii)}
    return cls(positions, radii, domain, info=info, arrays=per_sphere)


# --- extended XYZ (ASE, OVITO) ----------------------------------------------------------
def _atoms_for_file(p):
    atoms = p.to_atoms()
    radius = atoms.arrays.pop("radii")
    for k in ("porosim_positions", "porosim_radii"):
        atoms.arrays.pop(k, None)
    rest = {k: atoms.arrays.pop(k) for k in list(atoms.arrays) if k not in ("numbers", "positions")}
    atoms.set_array("radius", radius)  # right after pos: OVITO maps "radius" to Radius
    for k, v in rest.items():
        atoms.set_array(k, v)
    return atoms


def extxyz_bytes(p) -> bytes:
    """Extended XYZ through ASE: positions (Å, from the domain origin), ``radius`` (Å),
    ``Lattice`` and ``pbc`` from the domain; domain and info as JSON in the comment."""
    import ase.io
    atoms = _atoms_for_file(p)
    for k in [k for k in atoms.arrays if k.startswith("porosim_")]:
        if atoms.arrays[k].dtype.kind not in "biuf":
            atoms.arrays.pop(k)
    buf = _io.StringIO()
    ase.io.write(buf, atoms, format="extxyz")
    return buf.getvalue().encode()


def read_extxyz(path: Path, domain, cls: type):
    import ase.io
    from .io import packing_from_atoms
    atoms = ase.io.read(path, format="extxyz")
    if "radius" in atoms.arrays and "radii" not in atoms.arrays:
        atoms.set_array("radii", atoms.arrays.pop("radius"))
    return packing_from_atoms(atoms, cls, domain)


# --- LAMMPS data, atom_style sphere -----------------------------------------------------
def lammps_bytes(p, density: float | None = None) -> bytes:
    """LAMMPS data file (``units si``, ``atom_style sphere``): per atom
    ``id type diameter density x y z`` in m and kg/m3. ``density`` (kg/m3) defaults to
    ``p.arrays["density"]`` if present, else 1000. The first (comment) line holds the
    domain as JSON so porosim reads the file back exactly."""
    from .validate import check_positive
    if density is None:
        rho = np.asarray(p.arrays.get("density", np.full(len(p), 1000.0)), dtype=float)
    else:
        rho = np.full(len(p), check_positive("density", density))
    lo, hi = p.domain.bounds
    out = [f"porosim sphere packing, LAMMPS units si, atom_style sphere; porosim_domain="
           f"{json.dumps(p.domain.as_dict())}", "", f"{len(p)} atoms", "1 atom types", ""]
    for a, name in enumerate("xyz"):
        out.append(f"{float(lo[a])!r} {float(hi[a])!r} {name}lo {name}hi")
    out += ["", "Atoms # sphere", ""]
    out += [f"{i + 1} 1 {2 * r!r} {d!r} {x!r} {y!r} {z!r}"
            for i, (r, d, (x, y, z)) in enumerate(zip(p.radii.tolist(), rho.tolist(), p.positions.tolist()))]
    return ("\n".join(out) + "\n").encode()


def read_lammps(path: Path, domain, cls: type):
    """Read the ``Atoms # sphere`` section of a LAMMPS data file (``units si``)."""
    from .domains import Box, Domain
    lines = path.read_text().splitlines()
    m = re.search(r"porosim_domain=(\{.*\})\s*$", lines[0]) if lines else None
    bounds = {}
    atoms_at = None
    for k, line in enumerate(lines[1:], 1):
        s = line.split("#")[0].split()
        if len(s) == 4 and s[2].endswith("lo") and s[3].endswith("hi"):
            bounds[s[2][0]] = (float(s[0]), float(s[1]))
        if line.strip().startswith("Atoms"):
            style = line.split("#")[1].strip() if "#" in line else "sphere"
            if style != "sphere":
                raise FileFormatError(f"{str(path)!r} has atom_style {style!r}: porosim reads 'sphere'")
            atoms_at = k
            break
    if atoms_at is None:
        raise FileFormatError(f"{str(path)!r} has no 'Atoms' section")
    rows = []
    for line in lines[atoms_at + 1:]:
        s = line.split("#")[0].split()
        if not s:
            if rows:
                break
            continue
        if not s[0].lstrip("-").isdigit():
            break
        rows.append([float(v) for v in s[:7]])
    data = np.array(rows, dtype=float).reshape(-1, 7)
    data = data[np.argsort(data[:, 0], kind="stable")]
    if domain is None and m:
        domain = Domain.from_dict(json.loads(m.group(1)))
    if domain is None and len(bounds) == 3:
        lo = np.array([bounds[a][0] for a in "xyz"])
        hi = np.array([bounds[a][1] for a in "xyz"])
        domain = Box(hi - lo, origin=lo) if np.any(lo != 0) else Box(hi - lo)
    domain = _need_domain(domain, path, "LAMMPS data")
    return cls(data[:, 4:7], data[:, 2] / 2, domain, arrays={"density": data[:, 3]})


# --- CSV and NumPy ----------------------------------------------------------------------
def csv_bytes(p) -> bytes:
    """``# porosim_domain={json}`` then a header ``x,y,z,radius`` (m) and one row a sphere."""
    rows = "\n".join(f"{x!r},{y!r},{z!r},{r!r}" for (x, y, z), r in zip(p.positions.tolist(), p.radii.tolist()))
    return (f"# porosim_domain={json.dumps(p.domain.as_dict())}\nx,y,z,radius\n{rows}\n").encode()


def read_csv(path: Path, domain, cls: type):
    """Columns ``x, y, z`` and ``radius`` (or ``r``; or ``diameter``) in metres, by header."""
    from .domains import Domain
    text = path.read_text().splitlines()
    comments = [l for l in text if l.startswith("#")]
    body = [l for l in text if l.strip() and not l.startswith("#")]
    for c in comments:
        m = re.search(r"porosim_domain=(\{.*\})\s*$", c)
        if m and domain is None:
            domain = Domain.from_dict(json.loads(m.group(1)))
    if not body:
        raise FileFormatError(f"{str(path)!r} has no header line")
    header = [h.strip().lower() for h in body[0].split(",")]
    data = np.loadtxt(body[1:], delimiter=",", ndmin=2).reshape(-1, len(header))
    col = {h: data[:, k] for k, h in enumerate(header)}
    if not {"x", "y", "z"} <= set(col):
        raise FileFormatError(f"{str(path)!r} has columns {header}: needs x, y, z and radius")
    if "radius" in col or "r" in col:
        r = col.get("radius", col.get("r"))
    elif "diameter" in col:
        r = col["diameter"] / 2
    else:
        raise FileFormatError(f"{str(path)!r} has columns {header}: needs radius (or r, diameter)")
    return from_array(np.column_stack([col["x"], col["y"], col["z"], r]),
                      _need_domain(domain, path, "csv"), cls)


def npy_bytes(p) -> bytes:
    buf = _io.BytesIO()
    np.save(buf, np.column_stack([p.positions, p.radii]))
    return buf.getvalue()


def read_npy(path: Path, domain, cls: type):
    return from_array(np.load(path, allow_pickle=False), _need_domain(domain, path, "npy"), cls)
