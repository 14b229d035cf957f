"""Write an lbm result for ParaView as VTK XML images - no VTK needed.

Cell data: ``pressure`` (Pa), ``velocity`` (m/s, 3 components) and ``solid`` (0/1), on
the voxel grid with its origin and spacing in metres.

- :func:`write_vti`: one image (``.vti``) of the whole result.
- :func:`write_pvti`: a parallel image - an index ``NAME.pvti`` (``PImageData``) and one
  piece ``NAME/NAME_<i>.vti`` per slab along the flow axis, which ParaView (or
  ``pyvista.read``) opens as one image.  Extents count points, so for cell data two
  neighbouring pieces share the point plane between them: cells ``a:b`` along an axis are
  the point extent ``a b`` (the VTK file-format spec, and what VTK's own
  ``vtkXMLPImageDataWriter`` writes).  A result of R MPI ranks is written by its ranks,
  each its own slab (every rank calls it), as waLBerla and Palabos write per-rank pieces;
  rank 0 writes the index.  Any other result is written by the calling process, one slab
  in memory at a time.

All or nothing: the pieces are written into a new hidden folder beside the pieces' folder
and, only when every piece is complete, renamed to it by one process (rank 0), which then
writes the index atomically (:func:`porosim.io.atomic_write`).  A failure on any rank
raises :class:`porosim.errors.WriteError` on every rank, naming the path, removes the new
folder and leaves any older set of files as it was.  A process killed while writing
leaves its hidden ``.NAME.pieces-*`` folder.
"""

from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path

import numpy as np

from porosim.errors import WriteError
from porosim.io import atomic_write

from . import _comm

_TYPES = {np.dtype("float64"): "Float64", np.dtype("float32"): "Float32",
          np.dtype("int8"): "Int8"}
_XYZ = ("x", "y", "z")
#: (name, VTK type, components) of the cell data, in file order
_ARRAYS = (("pressure", np.dtype("float64"), 1), ("velocity", np.dtype("float64"), 3),
           ("solid", np.dtype("int8"), 1))
_BLOCK = 2 ** 22  # cells per block written (32 MB of velocity)


def _grid(ds):
    """(origin (x, y, z) of the whole image in m, spacing in m, cells (nx, ny, nz))."""
    dx = float(ds.attrs["lattice_spacing"])
    origin = [float(ds[c][0]) - dx / 2 for c in _XYZ]
    nz, ny, nx = ds["pressure"].shape
    return origin, dx, (nx, ny, nz)


def _extent(lo, hi):
    return " ".join(f"{a} {b}" for a, b in zip(lo, hi))


def _write_image(fh, ds, origin, dx, extent):
    """Write one ``ImageData`` file (raw appended data) of ``ds``, covering point ``extent``,
    to the open binary file ``fh``: one variable in memory at a time, the velocity's
    components-last copy a block of planes at a time."""
    nz, ny, nx = ds["pressure"].shape
    cells = nz * ny * nx
    header, offset = [], 0
    for name, dtype, ncomp in _ARRAYS:
        header.append(f'<DataArray type="{_TYPES[dtype]}" Name="{name}" '
                      f'NumberOfComponents="{ncomp}" format="appended" offset="{offset}"/>')
        offset += 8 + cells * ncomp * dtype.itemsize
    fh.write(('<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
              'byte_order="LittleEndian" header_type="UInt64">\n'
              f'<ImageData WholeExtent="{extent}" Origin="{origin[0]!r} {origin[1]!r} '
              f'{origin[2]!r}" Spacing="{dx!r} {dx!r} {dx!r}">\n<Piece Extent="{extent}">\n'
              '<CellData Scalars="pressure" Vectors="velocity">\n' + "\n".join(header)
              + '\n</CellData>\n</Piece>\n</ImageData>\n<AppendedData encoding="raw">\n_'
              ).encode())
    step = max(1, _BLOCK // max(1, ny * nx))
    for name, dtype, ncomp in _ARRAYS:
        fh.write(np.uint64(cells * ncomp * dtype.itemsize).tobytes())
        values = np.asarray(ds[name].values)  # x fastest ([z, y, x], C order)
        for k in range(0, nz, step):
            part = values[:, k:k + step] if ncomp == 3 else values[k:k + step]
            if ncomp == 3:  # components last
                part = np.moveaxis(part, 0, -1)
            fh.write(np.ascontiguousarray(part, dtype=dtype).data)
        del values
    fh.write(b"\n</AppendedData>\n</VTKFile>\n")


def _write_file(path, ds, origin, dx, extent):
    with open(path, "wb") as fh:
        _write_image(fh, ds, origin, dx, extent)


def write_vti(ds, path) -> Path:
    """Write ``ds`` (a Dataset from the lbm solver) to ``path`` (.vti), atomically."""
    origin, dx, n = _grid(ds)
    return atomic_write(Path(path), lambda tmp: _write_file(tmp, ds, origin, dx,
                                                            _extent((0, 0, 0), n)))


def _index(origin, dx, n, pieces) -> bytes:
    rows = [f'<PDataArray type="{_TYPES[dtype]}" Name="{name}" NumberOfComponents="{nc}"/>'
            for name, dtype, nc in _ARRAYS]
    rows += [f'<Piece Extent="{ext}" Source="{src}"/>' for ext, src in pieces]
    return ('<?xml version="1.0"?>\n<VTKFile type="PImageData" version="1.0" '
            'byte_order="LittleEndian" header_type="UInt64">\n'
            f'<PImageData WholeExtent="{_extent((0, 0, 0), n)}" GhostLevel="0" '
            f'Origin="{origin[0]!r} {origin[1]!r} {origin[2]!r}" Spacing="{dx!r} {dx!r} {dx!r}">\n'
            '<PCellData Scalars="pressure" Vectors="velocity">\n' + "\n".join(rows[:3])
            + "\n</PCellData>\n" + "\n".join(rows[3:]) + "\n</PImageData>\n</VTKFile>\n").encode()


def piece_bounds(ds, pieces=None):
    """(axis, cell boundaries along it) of the pieces: an MPI result's slabs (its
    ``mpi_piece_axis`` and ``mpi_piece_bounds`` attributes), else ``pieces`` (default 1)
    slabs of nearly equal thickness along z."""
    if pieces is None and "mpi_piece_bounds" in ds.attrs:
        return str(ds.attrs["mpi_piece_axis"]), [int(b) for b in ds.attrs["mpi_piece_bounds"]]
    n = int(ds.sizes["z"])
    pieces = 1 if pieces is None else int(pieces)
    if not 1 <= pieces <= n:
        from porosim.errors import ParameterError
        raise ParameterError(f"pieces={pieces!r} is invalid: must be 1 to {n} (the planes along z)")
    return "z", [round(i * n / pieces) for i in range(pieces + 1)]


def _distributed(ds):
    """``MPI.COMM_WORLD`` when ``ds`` is the result of this MPI job's ranks, else None."""
    ranks = int(ds.attrs.get("mpi_ranks", 1))
    if ranks <= 1:
        return None
    comm = _comm.world()
    return comm if comm is not None and comm.Get_size() == ranks else None


def _agree(comm, error, timeout, what):
    """Every rank's error message (None: success), the same list on every rank."""
    if comm is None:
        return [error]
    return _comm.allgather(comm, error, timeout, what)


def _raise_any(errors, path, left="no piece and no index were changed"):
    bad = [(r, e) for r, e in enumerate(errors) if e]
    if bad:
        where = "; ".join(f"rank {r}: {e}" if len(errors) > 1 else e for r, e in bad[:4])
        raise WriteError(f"writing the parallel VTK image {str(path)!r} failed ({where}); {left}")


def _share(comm, obj, timeout, what):
    """Rank 0's ``obj`` on every rank (``obj`` itself outside MPI)."""
    return obj if comm is None else _comm.bcast(comm, obj, timeout, what)


def _staging(path, folder):
    """A new hidden folder beside ``folder`` for the pieces (``.NAME.pieces-*``)."""
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder {str(path.parent)!r} does not exist")
    if folder.exists() and not folder.is_dir():
        raise FileExistsError(f"{str(folder)!r}, the pieces' folder, is a file")
    staging = path.parent / f".{folder.name}.pieces-{os.getpid()}-{secrets.token_hex(4)}"
    staging.mkdir()  # the umask's permissions, as the folder it becomes (not mkdtemp's 0700)
    return staging


def _swap_in(staging, folder, path, index):
    """Rename ``staging`` to ``folder`` (any older one is moved aside, then removed) and
    write the index ``path`` (bytes ``index``) atomically; on failure, undo the renames
    (the older pieces and index as they were, ``staging`` back) and raise."""
    old = staging.with_name(staging.name + "-old") if folder.exists() else None
    done = []
    try:
        if old is not None:
            os.replace(folder, old)
            done.append((old, folder))
        os.replace(staging, folder)
        done.append((folder, staging))
        atomic_write(path, lambda tmp: tmp.write_bytes(index))
    except Exception as exc:
        try:
            for src, dst in reversed(done):
                os.replace(src, dst)
        except OSError as undo:
            raise OSError(f"{exc}; undoing the renames failed too ({undo}): the older pieces "
                          f"are in {str(old)!r}") from exc
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_pvti(ds, path, *, pieces=None, timeout=300.0) -> Path:
    """Write ``ds`` (a Dataset from the lbm solver) as ``path`` (.pvti) and its pieces
    ``<stem>/<stem>_<i>.vti``; return ``path``.

    The pieces are the MPI ranks' slabs for a result of an MPI run (written by the ranks:
    every rank must call this, with the same ``path``), else ``pieces`` slabs along z written
    here.  ``timeout``: seconds a rank waits for the others.

    All or nothing: the pieces go to a new hidden folder beside ``<stem>/`` (made by rank
    0); once every rank's are complete, rank 0 renames it to ``<stem>/`` (an older one moved
    aside and removed) and writes the index atomically.  A failure anywhere removes the new
    folder and leaves any older pieces and index as they were."""
    path = Path(path)
    comm = _distributed(ds)
    rank = comm.Get_rank() if comm is not None else None
    axis, bounds = piece_bounds(ds, pieces)
    ai = _XYZ.index(axis)
    origin, dx, n = _grid(ds)
    folder = path.parent / path.stem
    filled = [i for i in range(len(bounds) - 1) if bounds[i + 1] > bounds[i]]
    mine = [i for i in filled if rank is None or i == rank]

    def extent(i):  # point extent of piece i: it shares its cut planes with its neighbours
        lo, hi = [0, 0, 0], list(n)
        lo[ai], hi[ai] = bounds[i], bounds[i + 1]
        return _extent(lo, hi)

    staging, error = None, None
    if rank in (None, 0):
        try:
            staging = _staging(path, folder)
        except OSError as exc:
            error = f"{type(exc).__name__}: {exc}"
    staging, failed = _share(comm, (staging, error), timeout, "the VTK pieces' folder")
    if failed is None:
        try:
            if not staging.is_dir():
                raise FileNotFoundError(f"folder {str(staging)!r} is not visible from this "
                                        "rank's host; write to a file system every rank sees")
            for i in mine:
                part = ds.isel({axis: slice(bounds[i], bounds[i + 1])})
                _write_file(staging / f"{path.stem}_{i}.vti", part, origin, dx, extent(i))
        except Exception as exc:  # OSError, a full disk, a failed read of a lazy slab ...
            error = f"{type(exc).__name__}: {exc}"
    errors = _agree(comm, error, timeout, "the VTK pieces")  # every rank's files are closed
    if any(errors):
        if staging is not None and rank in (None, 0):
            shutil.rmtree(staging, ignore_errors=True)
        _raise_any(errors, path)
    error = None
    if rank in (None, 0):
        index = [(extent(i), f"{path.stem}/{path.stem}_{i}.vti") for i in filled]
        try:
            _swap_in(staging, folder, path, _index(origin, dx, n, index))
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
            shutil.rmtree(staging, ignore_errors=True)
    _raise_any(_agree(comm, error, timeout, "the VTK index"), path)
    return path
