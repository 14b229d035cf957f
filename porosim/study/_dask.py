"""A sweep's cases on dask.distributed (imported only when a ``client`` is given)."""

from __future__ import annotations

import logging
import os
import uuid
from typing import Any, Callable

from ..errors import ParameterError, PorosimError
from ._sweep import _execute, failed


def thread_env(workers: int, cores: int | None = None) -> dict[str, str]:
    """Thread limits for each of ``workers`` local worker processes, so that numba and BLAS
    threads inside the cases share the cores instead of oversubscribing them.

    >>> thread_env(2, cores=4)["NUMBA_NUM_THREADS"]
    '2'
    """
    threads = str(max(1, (cores or os.cpu_count() or 1) // workers))
    return dict.fromkeys(("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), threads)


def connect(client: Any, workers: int | None) -> tuple[Any, list]:
    """``(Client, [objects to close])`` for ``client``: ``"local"`` (a new LocalCluster of
    ``workers`` single-threaded processes), a scheduler address, a Client or a cluster."""
    try:
        import distributed
    except ImportError as exc:
        raise PorosimError("client=... needs dask.distributed: pip install 'porosim[dask]'") from exc
    if isinstance(client, distributed.Client):
        return client, []
    if client == "local":
        n = workers or os.cpu_count() or 1
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, env=thread_env(n),
                                           dashboard_address=None, silence_logs=logging.WARNING)
        c = distributed.Client(cluster)
        return c, [c, cluster]
    if isinstance(client, str):
        try:
            c = distributed.Client(client, timeout="20s")
        except OSError as exc:
            raise PorosimError(f"cannot reach the Dask scheduler at {client!r}: {exc}") from exc
        return c, [c]
    if hasattr(client, "scheduler_address"):  # LocalCluster, dask-jobqueue's SLURMCluster ...
        c = distributed.Client(client)
        return c, [c]
    raise ParameterError(f"client={client!r} is invalid: must be None, 'local', a scheduler address "
                         "'tcp://host:8786', a distributed.Client or a cluster object")


def run(case: Callable, pending: list, client: Any, workers: int | None, raise_errors: bool,
        repeat: int, warmup: bool, done: Callable) -> None:
    """Submit every pending ``(index, setting, seed, key)`` and hand each record to
    ``done(key, setting, seed, record)`` as it arrives. A worker that dies takes its
    running cases with it; the scheduler reruns them elsewhere (a case that kills workers
    too often is recorded as failed), and ``done`` records each case once."""
    from distributed import as_completed
    c, owned = connect(client, workers)
    token, futures = uuid.uuid4().hex[:8], {}
    try:
        if warmup:  # every worker runs the first case once, unrecorded
            c.run(_execute, case, pending[0][1], pending[0][2], False)
        for _, point, seed, key in pending:
            fut = c.submit(_execute, case, point, seed, raise_errors, repeat, pure=False,
                           key=f"porosim-case-{key}-{token}")
            futures[fut.key] = (fut, key, point, seed)
        for fut in as_completed([f for f, *_ in futures.values()]):
            _, key, point, seed = futures[fut.key]
            try:
                rec = fut.result()
            except ParameterError:
                raise
            except Exception as exc:  # the case raised (errors="raise") or killed its workers
                if raise_errors:
                    raise
                rec = failed(exc, float("nan"))
            done(key, point, seed, rec)
    finally:
        c.cancel([f for f, *_ in futures.values() if not f.done()])
        for obj in owned:
            obj.close()
