"""MPI through mpi4py (the optional extra ``porosim-lbm[mpi]``), with a deadline on every wait.

A run is parallel when it was started by an MPI launcher (``mpiexec -n R``, ``srun``) with
R > 1 ranks and mpi4py is installed; otherwise nothing here imports mpi4py.  Every wait on
another rank - halo messages, the per-check sums, the start-up exchanges - polls its
requests against a deadline, so that a rank that died or hangs makes the others fail with
:class:`RankTimeout` (naming what they waited for) instead of hanging.
"""

from __future__ import annotations

import os
import sys
import time

from porosim.errors import PorosimError

# launchers' environment variables giving the world size: MPICH/Hydra and Intel MPI (PMI),
# Open MPI, PMIx (Slurm's srun --mpi=pmix), Slurm's PMI2
_SIZE_VARS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


class RankTimeout(PorosimError, TimeoutError):
    """Raised when another rank did not answer within ``mpi_timeout`` seconds (it died,
    hangs, or runs a different problem)."""


def launched_size() -> int:
    """World size announced by the launcher's environment (1 when there is none); the
    real size is asked from MPI only when this says > 1 or mpi4py is already imported."""
    for name in _SIZE_VARS:
        try:
            n = int(os.environ.get(name, "1"))
        except ValueError:
            continue
        if n > 1:
            return n
    return 1


#: Seconds between printing the reason and aborting the MPI job (the output's way out).
ABORT_GRACE = 1.0


def world():
    """``MPI.COMM_WORLD`` when this process is one of several MPI ranks, else None."""
    if launched_size() <= 1 and "mpi4py.MPI" not in sys.modules:
        return None
    try:
        from mpi4py import MPI
    except ImportError:
        return None
    comm = MPI.COMM_WORLD
    return comm if comm.Get_size() > 1 else None


def wait(requests, timeout: float, what: str, comm=None, abort: bool = True):
    """Wait for all ``requests`` (mpi4py Requests), at most ``timeout`` seconds; then print
    :class:`RankTimeout` and abort the whole MPI job (``abort``) or raise it."""
    from mpi4py import MPI
    if MPI.Request.Testall(requests):
        return
    start = time.monotonic()
    delay = 1e-6
    while not MPI.Request.Testall(requests):
        if time.monotonic() - start > timeout:
            rank = "" if comm is None else f"rank {comm.Get_rank()}: "
            exc = RankTimeout(f"lbm: {rank}no answer from another rank after {timeout:g} s while "
                              f"waiting for {what} (mpi_timeout={timeout:g}): a rank died, hangs, "
                              "or runs a different problem; aborting the MPI job")
            if abort:  # a hung rank would keep the job alive: end every rank
                print(f"{type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
                # mpiexec forwards a rank's output through its proxy; an abort at once can
                # kill the proxy before it has passed the message on (seen with MPICH)
                time.sleep(ABORT_GRACE)
                MPI.COMM_WORLD.Abort(3)
            raise exc
        time.sleep(delay)
        delay = min(2 * delay, 1e-3)


def barrier(comm, timeout: float, what: str):
    """Every rank has arrived (non-blocking barrier with a deadline)."""
    wait([comm.Ibarrier()], timeout, what, comm)


def allgather(comm, obj, timeout: float, what: str):
    """``comm.allgather(obj)`` after a timed barrier (a dead rank fails the barrier)."""
    barrier(comm, timeout, what)
    return comm.allgather(obj)


def bcast(comm, obj, timeout: float, what: str, root: int = 0):
    barrier(comm, timeout, what)
    return comm.bcast(obj, root=root)
