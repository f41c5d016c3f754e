"""One executor for all batch work: in-process, a local process pool, or a Dask cluster.

>>> from throttlelab.executor import get_executor
>>> with get_executor(scheduler="inprocess") as ex:
...     ex.map(abs, [-1, 2, -3])
[1, 2, 3]

:func:`get_executor` picks the executor:

* ``scheduler="inprocess"``: a loop in this process (:class:`InProcessExecutor`; the
  compiled kernels still use every core through numba's threads);
* ``scheduler="processes"``: a pool of single-threaded worker processes on this machine
  (:class:`~throttlelab.executor.pool.ProcessPool`, ``workers`` of them, default one per
  core);
* ``scheduler="tcp://HOST:PORT"`` (any Dask address): the Dask cluster behind that
  scheduler (:class:`~throttlelab.executor.cluster.DaskExecutor`; ``pip install -e
  ".[distributed]"``);
* ``scheduler=None``: the environment variable ``THROTTLELAB_SCHEDULER`` if set, else
  automatic: in-process for a job of fewer than two tasks (``n_tasks``), with
  ``workers=1`` or on a one-core machine; the process pool otherwise. Inside a worker
  (:func:`~throttlelab.executor.base.in_worker`) the answer is always in-process.

Results come back in the order of the items; the batch code reduces them in that order,
which makes its results independent of the executor (docs/scaleout.md).
"""

from __future__ import annotations

import os

from .._validate import count
from .base import (
    DEFAULT_CHUNK_SIZE,
    MIN_AUTO_CHUNK_SIZE,
    Executor,
    ExecutorError,
    InProcessExecutor,
    chunk_ranges,
    in_worker,
)

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "ENV_VAR",
    "MIN_AUTO_CHUNK_SIZE",
    "Executor",
    "ExecutorError",
    "InProcessExecutor",
    "chunk_ranges",
    "get_executor",
    "in_worker",
]

#: Environment variable naming the scheduler when none is given.
ENV_VAR = "THROTTLELAB_SCHEDULER"


def _capped(workers: int, n_tasks: int | None, cores: int) -> int:
    """``workers`` capped by the number of tasks (an idle process only costs its start-up);
    a warning when more processes than cores remain (they share the cores: no faster)."""
    if n_tasks is not None:
        workers = min(workers, max(1, int(n_tasks)))
    if workers > cores:
        import warnings

        warnings.warn(
            f"workers: {workers} worker processes on {cores} cores share them (each "
            "runs compiled simulations that fill a core): no faster than "
            f"{cores}",
            UserWarning,
            stacklevel=3,
        )
    return workers


def _check_workers(workers: object) -> int | None:
    if workers is None:
        return None
    return count(workers, "workers", minimum=1)


def get_executor(
    scheduler: str | None = None,
    *,
    workers: int | None = None,
    n_tasks: int | None = None,
    timeout_s: float | None = None,
) -> Executor:
    """The executor for a batch job (see the module docstring for the choice).

    Parameters
    ----------
    scheduler : str, optional
        ``"inprocess"``, ``"processes"``, a Dask scheduler address (``tcp://HOST:PORT``),
        or None (``$THROTTLELAB_SCHEDULER``, else automatic).
    workers : int, optional
        Worker processes of the local pool (>= 1; default: one per core, at most
        ``n_tasks``); more than ``n_tasks`` are capped to it, more than the cores give a
        warning. Not accepted with a Dask scheduler (the cluster has its workers).
    n_tasks : int, optional
        Number of tasks of the job (sizes the automatic choice and the pool).
    timeout_s : float, optional
        Seconds to wait for a Dask scheduler (default
        :data:`~throttlelab.executor.cluster.CONNECT_TIMEOUT_S`).

    Returns
    -------
    Executor
        Use it as a context manager, or call its ``close()``.

    Raises
    ------
    ExecutorError
        The scheduler is not ``inprocess``, ``processes`` or ``tcp://HOST:PORT``; the Dask
        scheduler cannot be reached, is not a Dask scheduler (a silent port, an HTTP
        server), has no workers, or Dask is not installed.
    """
    from .pool import ProcessPool, local_cores

    workers = _check_workers(workers)
    if in_worker():
        return InProcessExecutor()
    chosen = scheduler if scheduler is not None else (os.environ.get(ENV_VAR) or None)
    if chosen is not None and not isinstance(chosen, str):
        raise ValueError(f"scheduler: expected a string or None, got {chosen!r}")
    chosen = chosen.strip() if chosen else None
    if chosen == "inprocess":
        return InProcessExecutor()
    if chosen == "processes":
        if workers is not None:
            workers = _capped(workers, n_tasks, local_cores())
        return ProcessPool(workers or min(local_cores(), max(1, n_tasks or local_cores())))
    if chosen:
        if workers is not None:
            raise ValueError(
                "workers: a Dask cluster has its own workers; --workers sizes the local "
                "process pool only"
            )
        from .address import parse_address

        parse_address(chosen)  # a malformed address is refused before Dask is imported
        from .cluster import CONNECT_TIMEOUT_S, DaskExecutor

        return DaskExecutor(chosen, timeout_s=timeout_s or CONNECT_TIMEOUT_S)
    cores = local_cores()
    if workers is not None:
        workers = _capped(workers, n_tasks, cores)
        return ProcessPool(workers) if workers > 1 else InProcessExecutor()
    if n_tasks is None or n_tasks < 2 or cores < 2:
        return InProcessExecutor()
    return ProcessPool(min(cores, n_tasks))
