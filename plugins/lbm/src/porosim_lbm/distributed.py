"""The ``lbm`` solver on R MPI ranks: one lattice cut into slabs along the flow axis.

``mpiexec -n R porosim run scene.toml`` (or ``srun``, or ``mpiexec -n R python script.py``)
starts R copies of the same program; each packs the same (seeded) packing, and the solver,
seeing R > 1 ranks, runs here instead of in one process:

1. decomposition (:mod:`porosim_lbm.decomposition`): provisional slabs of equal volume are
   voxelised, their fluid cells per plane gathered (a vector of one number per plane), and
   the final cuts balance the fluid cells; the table is printed by rank 0, a line per rank;
2. each rank voxelises only its own planes from the spheres that reach them, takes one
   solid ghost plane from each neighbour, and checks percolation jointly (slab labels
   joined across the cuts on rank 0 - label numbers, never voxels);
3. the run (:class:`porosim_lbm._slab.SlabProblem`): halo exchange overlapped with the
   inner update; every convergence decision is taken from sums every rank holds equally;
4. the result (:mod:`porosim_lbm._results`): scalars from per-plane sums every rank holds;
   the fields gathered to rank 0 (small runs) or left in per-rank netCDF pieces that every
   rank's Dataset reads lazily (``fields``).

Same result as one process: populations and fields bitwise, k within a few ulp (sums
added in another order; the tests ask for 1e-12).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import socket
import sys
import time
import warnings
from collections import deque

import numpy as np
from scipy import ndimage

import porosim
from porosim.errors import ParameterError, PorosimError
from porosim.image import voxelise

from . import _comm, _results, decomposition
from ._driver import Diverged, solve
from ._slab import SlabProblem, near_slab
from .connectivity import _STRUCT
from .lattice import CS2, MAGIC, viscosity
from .reference import kozeny_carman

_AXES = ("x", "y", "z")
_ORDER = {"z": [0, 1, 2], "y": [0, 2, 1], "x": [2, 1, 0]}
_PERM = {"z": (0, 1, 2), "y": (1, 0, 2), "x": (2, 1, 0)}


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def slab_solid(packing, dx, shape, centres, radii, periodic, axis, nb, z0, z1):
    """Solid mask of internal planes ``z0:z1`` (flow along internal z, ``nb`` open buffer
    planes at each end in the pressure drive), voxelised from the spheres that reach it."""
    ax = _AXES.index(axis)
    perm = _PERM[axis]
    n_axis = shape[2 - ax]
    s0, s1 = max(z0 - nb, 0), min(z1 - nb, n_axis)
    m = max(s1 - s0, 0)
    local_shape = list(shape)
    local_shape[2 - ax] = m
    solid = np.zeros(local_shape, dtype=np.bool_)
    if m:
        keep = near_slab(centres[:, ax], radii, s0, s1, n_axis, periodic[ax], margin=0)
        solid = voxelise(centres[keep], radii[keep], shape, periodic, window=(axis, s0, s1))
        domain = packing.domain
        if not isinstance(domain, porosim.Box):  # curved domains: outside counts as solid
            lo = np.asarray(domain.bounds[0], dtype=float)
            ranges = [np.arange(n) for n in (shape[2], shape[1], shape[0])]  # x, y, z
            ranges[ax] = ranges[ax][s0:s1]
            x, y, z = (r + 0.5 for r in ranges)
            for kk, zk in enumerate(z):
                yy, xx = np.meshgrid(y, x, indexing="ij")
                pts = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, zk)]) * dx + lo
                solid[kk] |= (domain.signed_distance(pts) > 0).reshape(solid.shape[1:])
    internal = solid.transpose(perm)
    nz_total = n_axis + 2 * nb
    below = max(0, min(nb, z1) - z0)
    above = max(0, z1 - max(z0, nz_total - nb))
    pad = internal.shape[1:]
    return np.ascontiguousarray(np.concatenate([np.zeros((below,) + pad, bool), internal,
                                                np.zeros((above,) + pad, bool)], axis=0))


def _exchange_planes(comm, below_rank, above_rank, first, last, timeout, what):
    """Send ``first`` to the rank below and ``last`` to the rank above; return (plane from
    below, plane from above), None where there is no neighbour."""
    reqs = []
    got_below = None if below_rank is None else np.empty_like(last)
    got_above = None if above_rank is None else np.empty_like(first)
    if below_rank is not None:
        reqs.append(comm.Irecv(got_below, source=below_rank, tag=21))
        reqs.append(comm.Isend(np.ascontiguousarray(first), dest=below_rank, tag=22))
    if above_rank is not None:
        reqs.append(comm.Irecv(got_above, source=above_rank, tag=22))
        reqs.append(comm.Isend(np.ascontiguousarray(last), dest=above_rank, tag=21))
    _comm.wait(reqs, timeout, what, comm)
    return got_below, got_above


def percolates(comm, fluid, periodic, has_sample, timeout):
    """:func:`porosim_lbm.connectivity.percolates` of the sample spread over the ranks.

    ``fluid``: this rank's sample planes [z, y, x] (may be empty); ``periodic`` (x, y, z).
    Each rank labels its planes (18-connectivity, as one process does); labels are joined
    across periodic x/y faces (same cell, like one process), across the cuts between
    consecutive slabs (the five D3Q19 offsets through a plane, like labelling across) and
    across the periodic z face (same cell, winding +1); rank 0 walks the graph.
    """
    rank, size = comm.Get_rank(), comm.Get_size()
    chain = [r for r in range(size) if has_sample[r]]
    if fluid.shape[0]:
        labels, n = ndimage.label(fluid, structure=_STRUCT)
    else:
        labels, n = np.zeros((0,) + fluid.shape[1:], dtype=np.int32), 0
    edges = []  # (rank_a, label_a, rank_b, label_b, z shift)
    for arr_axis, p_axis in ((2, 0), (1, 1)):
        if periodic[p_axis] and n:
            hi = np.take(labels, -1, axis=arr_axis)
            lo = np.take(labels, 0, axis=arr_axis)
            both = (hi > 0) & (lo > 0)
            for a, b in set(zip(hi[both].tolist(), lo[both].tolist())):
                edges.append((rank, a, rank, b, 0))
    # joins across the cuts: each slab receives the last label plane of the slab before it
    pos = chain.index(rank) if rank in chain else None
    prev = nxt = None
    if pos is not None:
        if pos > 0 or periodic[2]:
            prev = chain[pos - 1] if pos > 0 else chain[-1]
        if pos < len(chain) - 1 or periodic[2]:
            nxt = chain[pos + 1] if pos < len(chain) - 1 else chain[0]
    reqs, got = [], None
    if pos is not None:
        if prev is not None:
            got = np.empty(fluid.shape[1:], dtype=labels.dtype)
            reqs.append(comm.Irecv(got, source=prev, tag=31))
        if nxt is not None:
            reqs.append(comm.Isend(np.ascontiguousarray(labels[-1]), dest=nxt, tag=31))
    _comm.wait(reqs, timeout, "the percolation labels", comm)
    if got is not None:
        mine = labels[0]
        wrap = periodic[2] and pos == 0
        offsets = [(0, 0)] if wrap else [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]
        ny, nx = mine.shape
        for dy, dx in offsets:
            a = got[max(0, -dy): ny - max(0, dy), max(0, -dx): nx - max(0, dx)]
            b = mine[max(0, dy): ny - max(0, -dy), max(0, dx): nx - max(0, -dx)]
            both = (a > 0) & (b > 0)
            for la, lb in set(zip(a[both].tolist(), b[both].tolist())):
                edges.append((prev, la, rank, lb, 1 if wrap else 0))
    ends = (set(np.unique(labels[0][labels[0] > 0]).tolist()) if n and pos == 0 else set(),
            set(np.unique(labels[-1][labels[-1] > 0]).tolist()) if n and pos == len(chain) - 1
            else set())
    parts = _comm.allgather(comm, (n, edges, ends), timeout, "the percolation graph")
    answer = None
    if rank == 0:
        answer = _walk(parts, periodic)
    return bool(_comm.bcast(comm, answer, timeout, "the percolation answer"))


def _walk(parts, periodic):
    """Breadth-first walk over the labels of all ranks (as one process does)."""
    base = np.concatenate([[0], np.cumsum([p[0] for p in parts])]).astype(int)
    total = int(base[-1])
    if total == 0:
        return False
    adj = [[] for _ in range(total)]
    for _, edges, _ in parts:
        for ra, la, rb, lb, s in edges:
            a, b = base[ra] + la - 1, base[rb] + lb - 1
            adj[a].append((b, s))
            adj[b].append((a, -s))
    first = {base[r] + lab - 1 for r, p in enumerate(parts) for lab in p[2][0]}
    last = {base[r] + lab - 1 for r, p in enumerate(parts) for lab in p[2][1]}
    offset = {}
    for start in range(total):
        if start in offset:
            continue
        offset[start] = 0
        queue, members, winding = deque([start]), [start], False
        while queue:
            a = queue.popleft()
            for b, s in adj[a]:
                want = offset[a] + s
                if b not in offset:
                    offset[b] = want
                    members.append(b)
                    queue.append(b)
                elif want != offset[b]:
                    winding = True
        if periodic[2]:
            if winding:
                return True
        elif set(members) & first and set(members) & last:
            return True
    return False


def same_packing(comm, packing, timeout):
    """Every rank must hold the same spheres (each packs them itself: a packer without a
    seed draws different ones per rank); else PorosimError on every rank, before work."""
    h = hashlib.sha1(np.ascontiguousarray(packing.positions, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(packing.radii, dtype=np.float64).tobytes())
    h.update(repr([np.asarray(b, float).tolist() for b in packing.domain.bounds]).encode())
    digests = _comm.allgather(comm, h.hexdigest(), timeout, "the packing check")
    if len(set(digests)) > 1:
        groups = sorted({d: [r for r, e in enumerate(digests) if e == d] for d in digests}.values())
        raise PorosimError(f"lbm: the {comm.Get_size()} MPI ranks hold different packings "
                           f"(ranks grouped by packing: {groups}); every rank packs its own, so "
                           "give the packer a seed (or read the packing from a file)")


def run(solver, packing, progress, comm):
    """:meth:`LBMSolver._run` on the ranks of ``comm``; every rank returns the Dataset."""
    with contextlib.ExitStack() as undo:  # what a failed run undoes (the temporary folder)
        ds = _run(solver, packing, progress, comm, undo)
        undo.pop_all()
    return ds


def _run(solver, packing, progress, comm, undo):
    """The run; ``undo`` (:class:`contextlib.ExitStack`): what to undo if it fails."""
    rank, size = comm.Get_rank(), comm.Get_size()
    T = solver.mpi_timeout
    same_packing(comm, packing, T)
    dx, shape, (centres, radii), periodic = solver._geometry(packing)
    drive = solver._choose_drive(periodic)
    if solver.warm_start is True:
        raise ParameterError(f"warm_start=True is invalid with MPI ({size} ranks): warm starts "
                             "run in one process only; use warm_start=False")
    if solver.streaming == "aa":
        raise ParameterError(f"streaming='aa' is invalid with MPI ({size} ranks): the parallel "
                             "run streams with two lattices; use streaming='auto' or 'two'")
    if solver.kernel == "pores":
        raise ParameterError(f"kernel='pores' is invalid with MPI ({size} ranks): the parallel "
                             "run uses the dense kernel; use kernel='auto' or 'dense', or "
                             "mpi='off'")
    axis = solver.axis
    ax = _AXES.index(axis)
    perm, order = _PERM[axis], _ORDER[axis]
    iper = tuple(periodic[order[i]] for i in range(3))
    n_axis = shape[2 - ax]
    nb = 0
    if drive == "pressure":
        nb = solver.buffer if solver.buffer is not None else 2 + solver.resolution // 32
    nz = n_axis + 2 * nb
    ishape = (nz,) + tuple(shape[p] for p in perm[1:])
    plane_cells = ishape[1] * ishape[2]
    if solver.decomposition is not None:
        bounds = decomposition.from_counts(solver.decomposition, nz, size)
    else:
        decomposition.check_ranks(nz, size)
        prov = decomposition.balanced(np.ones(nz), size)
        local = slab_solid(packing, dx, shape, centres, radii, periodic, axis, nb,
                           prov[rank], prov[rank + 1])
        counts = np.count_nonzero(~local, axis=(1, 2))
        weights = np.concatenate(_comm.allgather(comm, counts, T, "the fluid cells per plane"))
        if solver.balance == "volume":
            weights = np.ones(nz)
        bounds = decomposition.balanced(weights, size)
    z0, z1 = int(bounds[rank]), int(bounds[rank + 1])
    t_vox = time.perf_counter()
    solid = slab_solid(packing, dx, shape, centres, radii, periodic, axis, nb, z0, z1)
    t_vox = time.perf_counter() - t_vox
    ends_periodic = drive == "force" and iper[2]
    lower = rank - 1 if rank > 0 else (size - 1 if ends_periodic else None)
    upper = rank + 1 if rank < size - 1 else (0 if ends_periodic else None)
    halo = _exchange_planes(comm, lower, upper, solid[0], solid[-1], T, "the solid ghost planes")
    # sample planes of this slab (without the pressure drive's buffers)
    a, b = max(z0, nb) - z0, min(z1, nz - nb) - z0
    sample_part = solid[a:b] if b > a else solid[:0]
    nsolid, nfluid = int(sample_part.sum()), int((~solid).sum())
    stats = _comm.allgather(comm, (nsolid, nfluid, b > a, socket.gethostname(), os.getpid()),
                            T, "the slab statistics")
    n_sample = n_axis * plane_cells
    solid_total = sum(s[0] for s in stats)
    porosity = 1.0 - solid_total / n_sample
    if rank == 0:
        _log(decomposition.table(bounds, [s[1] for s in stats], plane_cells))
    threads = solver.threads if solver.threads is not None else 1
    _log(f"lbm[mpi] rank {rank}/{size} on {socket.gethostname()} (pid {os.getpid()}): planes "
         f"{z0}-{z1 - 1} of {nz} ({z1 - z0} planes, {nfluid} fluid cells), {threads} thread(s), "
         f"voxelised in {t_vox:.3g} s")
    if threads * size > (os.cpu_count() or 1) and rank == 0:
        warnings.warn(f"lbm: {size} ranks x threads={threads} > {os.cpu_count()} cores: the "
                      "ranks oversubscribe the machine", stacklevel=4)
    # the single-process checks, on the whole
    solver._check_lattice(packing, dx, np.broadcast_to(np.array(solid_total > 0), shape), radii,
                          periodic, drive)
    sample = (nb, nz - nb)
    mean_d = 2.0 * float(np.mean(radii)) if len(radii) else float(min(shape))
    connected = percolates(comm, ~sample_part, iper if drive == "force" else (False,) * 3,
                           [s[2] for s in stats], T)
    nu = viscosity(solver.tau)
    eps = max(porosity, 1e-3)
    k_est = kozeny_carman(min(eps, 0.999), mean_d)
    u_pore = min(solver.reynolds * nu / mean_d, 0.01)
    force = min(u_pore * eps * nu / max(k_est, 1e-12), 1e-3)
    result = None
    icentres = centres[:, order] + np.array([0.0, 0.0, nb])
    folder, hold = None, None
    if _results.mode(solver, n_sample) == "pieces":  # checked before the run
        folder, hold = _results.prepare_folder(comm, solver.fields_folder, T, undo)
    if connected:
        if rank == 0:
            solver._warn_accuracy(packing, dx, radii)
        problem = SlabProblem(solid, halo, z0, nz, comm, (lower, upper), iper, timeout=T,
                              drive=drive, collision=solver.collision, tau=solver.tau,
                              magic=MAGIC, precision=solver.precision,
                              equilibrium=solver.equilibrium, kernel="dense",
                              spheres=(icentres, radii), boundary=solver.boundary,
                              threads=threads, streaming="two")
        if drive == "pressure":
            problem.watch_planes((sample[0] - 1, sample[0] - 2, sample[1], sample[1] + 1))
        drho = min(force * nz / CS2, 1e-2)
        try:
            result = solve(problem, force=force, drho=drho, sample=sample,
                           tolerance=solver.tolerance, criterion=solver.criterion,
                           max_steps=solver.max_steps, check_every=solver.check_every,
                           progress=progress and rank == 0, k_scale=dx * dx, k_unit="m2")
        except Diverged as exc:
            raise solver._diverged(str(exc), dx) from exc
        k_last = result["permeability"]
        if not (math.isfinite(k_last) and k_last > 0):
            raise solver._diverged(f"k = {k_last * dx * dx:.6g} m2 after {result['steps']} steps "
                                   "although the pores connect the ends: a permeability must be > 0",
                                   dx)
        if not result["converged"] and rank == 0:
            from .solver import SlowConvergenceWarning
            warnings.warn(solver._not_converged(result, dx), SlowConvergenceWarning, stacklevel=3)
        result["streaming"] = "two"
        result["kernel"] = "dense"
        rho, u = problem.fields(force if drive == "force" else 0.0)
        rate = result["steps"] * solid.size / result["wall_time"] / 1e6
        timing = (rate, problem.comm_time, result["wall_time"])
        del problem  # the lattice (38 values per cell) is freed before the result is built
    else:
        if rank == 0:
            warnings.warn("lbm: the pore space has no connected path along "
                          f"axis={axis!r}: permeability is 0", stacklevel=3)
        rho = np.ones(solid.shape)
        u = np.zeros((3,) + solid.shape)
        timing = (0.0, 0.0, 0.0)
    geo = {"packing": packing, "dx": dx, "axis": axis, "perm": perm, "order": order,
           "drive": drive, "force": force, "nu": nu, "mean_d": mean_d, "porosity": porosity,
           "nb": nb, "n_sample": n_axis, "plane_cells": plane_cells, "connected": connected}
    z_first = max(z0, nb) - nb
    ds = _results.dataset(comm, solver, geo, (rho[a:b], u[:, a:b], solid[a:b], z_first), result,
                          T, folder, hold)
    timings = _comm.allgather(comm, timing, T, "the timings")
    cuts = np.clip(np.asarray(bounds) - nb, 0, n_axis)
    ds.attrs.update({
        "mpi_ranks": size,
        "mpi_decomposition": [int(v) for v in np.diff(bounds)],
        "mpi_fluid_cells": [int(s[1]) for s in stats],
        "mpi_hosts": sorted({s[3] for s in stats}),
        "mpi_mlups_per_rank": [float(t[0]) for t in timings],
        "mpi_halo_wait_time": [float(t[1]) for t in timings],
        "mpi_piece_axis": axis,
        "mpi_piece_bounds": [int(c) for c in cuts],
    })
    return ds
