"""The result of an MPI run: each rank's slab of the fields, gathered or left in pieces.

Every rank turns its sample planes into SI fields (:mod:`porosim_lbm._fields`) from
scalars that every rank computes identically (per-plane sums, all-gathered: one vector of
a few numbers per plane).  Then either

- ``gather``: rank 0 concatenates the slabs and every rank receives the Dataset (the whole
  fields, 33 bytes per cell, in every process), or
- ``pieces``: every rank writes its slab to ``<folder>/fields_<rank>.nc`` (atomically) and
  every rank opens the pieces lazily (as ``xarray.open_mfdataset``, dask: chunks of at most a
  rank's slab and ``CHUNK_BYTES`` of velocity): no process holds the whole fields; reading
  or writing the result (``porosim run``'s result.nc on rank 0) streams them a few chunks
  (one per dask thread) at a time.

A failure on any rank (an unwritable folder) is raised on every rank, naming the path.
The default folder (``fields_folder=None``) is temporary: :mod:`porosim_lbm._scratch`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from porosim.errors import WriteError
from porosim.io import write_dataset

from . import _comm, _fields, _scratch

BYTES_PER_CELL = 3 * 8 + 8 + 1  # velocity, pressure, solid
#: largest chunk of the lazy velocity (bytes): dask reads or writes a few chunks at once (one
#: per thread), so this, not a rank's slab, bounds the memory of streaming the result
CHUNK_BYTES = 64 * 2 ** 20


def mode(solver, cells: int) -> str:
    """``gather`` or ``pieces`` for a result of ``cells`` sample cells."""
    if solver.fields != "auto":
        return solver.fields
    from .solver import GATHER_UP_TO
    import importlib.util
    big = cells * BYTES_PER_CELL > GATHER_UP_TO
    return "pieces" if big and importlib.util.find_spec("dask") is not None else "gather"


def _errors(comm, error, timeout, what):
    return [(r, e) for r, e in enumerate(_comm.allgather(comm, error, timeout, what)) if e]


def prepare_folder(comm, folder, timeout, undo):
    """(the pieces' folder, this rank's :class:`~porosim_lbm._scratch.Hold` on it or None):
    ``folder``, or for None a new temporary one that the ranks hold until their results
    are gone (:mod:`porosim_lbm._scratch`); made by rank 0 and checked writable by every
    rank before any work, else WriteError on every rank.  ``undo``
    (:class:`contextlib.ExitStack`) releases the hold if the run fails."""
    made, error, hold = None, None, None
    if comm.Get_rank() == 0:
        try:
            if folder is None:
                made = tempfile.mkdtemp(prefix="porosim-lbm-fields-")
            else:
                Path(folder).mkdir(exist_ok=True)
                made = str(Path(folder).resolve())
        except OSError as exc:
            error = f"{type(exc).__name__}: {exc}"
    made, error = _comm.bcast(comm, (made, error), timeout, "the fields folder")
    if error is None:
        probe = Path(made) / f".probe.{comm.Get_rank()}.{os.getpid()}"
        try:
            if not Path(made).is_dir():
                raise FileNotFoundError(f"folder {made!r} is not visible from this rank's host; "
                                        "give fields_folder on a file system every rank sees")
            if folder is None:  # the hold's marker is the probe
                hold = _scratch.Hold(Path(made), comm.Get_rank())
                undo.callback(hold.release)
            else:
                probe.write_bytes(b"")
                probe.unlink()
        except OSError as exc:
            error = f"{type(exc).__name__}: {exc}"
    bad = _errors(comm, error, timeout, "the fields folder check")
    if bad:
        if folder is None and made is not None and comm.Get_rank() == 0:
            shutil.rmtree(made, ignore_errors=True)  # the ranks' markers are made: ours
        where = "; ".join(f"rank {r}: {e}" for r, e in bad[:4])
        raise WriteError(f"lbm: fields_folder={folder if folder is None else str(folder)!r}: the "
                         f"pieces of the result cannot be written ({where}); give a writable "
                         "folder (fields_folder=...) or fields='gather'")
    return Path(made), hold


def dataset(comm, solver, geo, slab, result, timeout, folder=None, hold=None):
    """The Dataset on every rank.  ``geo``: dict of the run's geometry (packing, dx, axis,
    perm, order, drive, force, nu, mean_d, porosity, nb, n_sample, plane_cells, connected);
    ``slab``: (rho, u, solid) of this rank's sample planes (internal frame) and the sample
    plane of its first plane; ``folder``: the pieces' folder, None to gather; ``hold``: this
    rank's hold on a temporary ``folder``, kept by the Dataset's readers."""
    rank = comm.Get_rank()
    rho, u, solid, z_first = slab
    fluid = ~solid
    k_lat = result["permeability"] if result else 0.0
    n_sample, drive = geo["n_sample"], geo["drive"]
    g_force = _fields.force_gradient(geo["force"], k_lat)
    sums = _fields.plane_sums(rho, u, fluid, drive, g_force, z_first, n_sample)
    sums = np.concatenate(_comm.allgather(comm, sums, timeout, "the result's plane sums"))
    sc = solver._scale(sums, drive, geo["force"], k_lat, geo["nu"], geo["dx"],
                       n_sample * geo["plane_cells"])
    lo = np.asarray(geo["packing"].domain.bounds[0], dtype=float)
    piece = None
    if rho.shape[0]:
        velocity, pressure = _fields.physical(rho, u, fluid, sc, drive, z_first, n_sample,
                                              geo["perm"], geo["order"])
        solid_phys = np.ascontiguousarray(solid.transpose(geo["perm"])).astype(np.int8)
        piece = _fields.field_dataset(lo, geo["dx"], velocity, pressure, solid_phys,
                                      geo["axis"], start=z_first)
    args = (sc, geo["porosity"], drive, geo["nb"], result, geo["force"], geo["nu"],
            geo["mean_d"], geo["connected"])
    if folder is None:
        _comm.barrier(comm, timeout, "the result fields")
        gathered = comm.gather(piece, root=0)
        ds = None
        if rank == 0:
            import xarray as xr
            fields = xr.concat([g for g in gathered if g is not None], dim=geo["axis"])
            ds = solver._assemble(geo["packing"], geo["dx"], fields, *args)
        ds = _comm.bcast(comm, ds, timeout, "the result Dataset")
        ds.attrs["mpi_fields"] = "gathered"
        return ds
    path, error = folder / f"fields_{rank}.nc", None
    if piece is not None:
        try:
            write_dataset(piece, path)
        except Exception as exc:  # WriteError, ParameterError (the folder went away) ...
            error = str(exc)
    piece = None  # the slab's arrays are in the file now
    bad = _errors(comm, error, timeout, "the result's pieces")
    if bad:
        where = "; ".join(f"rank {r}: {e}" for r, e in bad[:4])
        raise WriteError(f"lbm: writing the result's pieces in {str(folder)!r} failed ({where})")
    ranks = [r for r, n in enumerate(_comm.allgather(comm, rho.shape[0], timeout,
                                                     "the pieces' sizes")) if n]
    fields = _open_pieces([folder / f"fields_{r}.nc" for r in ranks], geo["axis"],
                          max(1, CHUNK_BYTES // (3 * 8 * geo["plane_cells"])), hold)
    ds = solver._assemble(geo["packing"], geo["dx"], fields, *args)
    ds.attrs.update({"mpi_fields": "pieces", "fields_folder": str(folder)})
    return ds


def _open_pieces(paths, axis, planes, hold):
    """The pieces ``paths`` as one lazy Dataset along ``axis`` (dask chunks of at most
    ``planes`` planes), as ``xarray.open_mfdataset`` opens them; each piece's file manager
    is attached to ``hold`` (if any), so the folder lives as long as anything reads it."""
    import xarray as xr
    from xarray.backends import NetCDF4DataStore
    stores = [NetCDF4DataStore.open(os.fspath(p), mode="r") for p in paths]
    if hold is not None:
        for store in stores:
            hold.attach(store._manager)  # what opens the file, referenced by every lazy array
    parts = [xr.open_dataset(store, chunks={axis: planes}) for store in stores]
    return xr.combine_nested(parts, concat_dim=axis, data_vars="minimal", coords="minimal",
                             compat="override")
