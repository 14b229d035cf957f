"""A sweep's cases on dask.distributed (imported only when a ``client`` is given)."""

from __future__ import annotations

import logging
import os
import uuid
from typing import Any, Callable

from ..errors import ParameterError, PorosimError


def connect(client: Any, workers: int | None) -> tuple[Any, list]:
    """``(Client, [what to close])`` for ``"local"`` (a new LocalCluster of ``workers``
    single-threaded processes whose numba and BLAS threads share the cores), a scheduler
    address, a Client or a cluster object.

    >>> connect(3.5, None)
    Traceback (most recent call last):
    ...
    porosim.errors.ParameterError: client=3.5 is invalid: must be None, 'local', a scheduler address ...
    """
    try:
        import distributed
    except ImportError as exc:
        raise PorosimError("client=... needs dask.distributed: pip install 'porosim[dask]'") from exc
    if isinstance(client, distributed.Client):
        return client, []
    if client == "local":
        n = workers or os.cpu_count() or 1
        env = dict.fromkeys(("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"),
                            str(max(1, (os.cpu_count() or 1) // n)))
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, env=env,
                                           dashboard_address=None, silence_logs=logging.WARNING)
        return distributed.Client(cluster), [cluster]
    if not isinstance(client, str) and not hasattr(client, "scheduler_address"):  # LocalCluster, SLURMCluster ...
        raise ParameterError(f"client={client!r} is invalid: must be None, 'local', a scheduler address "
                             "'tcp://host:8786', a distributed.Client or a cluster object")
    try:
        return distributed.Client(client, **({"timeout": "20s"} if isinstance(client, str) else {})), []
    except OSError as exc:
        raise PorosimError(f"cannot reach the Dask scheduler at {client!r}: {exc}") from exc


def run(case: Callable, pending: list, client: Any, workers: int | None, raise_errors: bool,
        repeat: int, warmup: bool, done: Callable, *, execute: Callable, failed: Callable) -> None:
    """Submit every pending ``(index, setting, seed, key)``; hand each record to ``done(key,
    setting, seed, record)`` as it arrives (``execute`` and ``failed`` come from the sweep module). A worker that dies takes its running cases with
    it; the scheduler reruns them elsewhere (a case that kills workers too often is recorded
    as failed), and ``done`` records each case once."""
    from distributed import as_completed
    (c, owned), futures = connect(client, workers), {}
    try:
        if warmup:  # every worker runs the first case once, unrecorded
            c.run(execute, case, pending[0][1], pending[0][2], False)
        for _, point, seed, key in pending:
            fut = c.submit(execute, case, point, seed, raise_errors, repeat, pure=False,
                           key=f"porosim-case-{key}-{uuid.uuid4().hex[:8]}")
            futures[fut] = (key, point, seed)
        for fut in as_completed(list(futures)):
            try:
                rec = fut.result()
            except ParameterError:
                raise
            except Exception as exc:  # the case raised with errors="raise", or it killed its workers
                if raise_errors:
                    raise
                rec = failed(exc, float("nan"))
            done(*futures[fut], rec)
    finally:
        c.cancel([f for f in futures if not f.done()])
        if c is not client:
            c.close()
        for obj in owned:
            obj.close()
