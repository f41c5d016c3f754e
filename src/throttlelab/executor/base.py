"""The executor interface, its error, the in-process executor and the chunking of a batch.

An :class:`Executor` runs one module-level function over a list of independent items and
returns the results **in the order of the items**, whatever order they finished in; the
batch code (Monte Carlo chunks, tolerated-sigma trials, the comparison's controllers)
reduces them in that order, so a result never depends on the executor, the number of
workers or the chunk size. Three kinds exist: ``"inprocess"`` (this class, a plain loop;
the compiled kernels use every core through numba's threads), ``"processes"``
(:mod:`~throttlelab.executor.pool`) and ``"dask"`` (:mod:`~throttlelab.executor.cluster`).

Work running inside a worker (a pool process or a Dask task) is marked by
:func:`in_worker`; :func:`~throttlelab.executor.get_executor` then always answers
in-process, so a task never starts a pool or connects to a scheduler of its own.

Pickling: a task's arguments travel to pool and Dask workers by pickle (a controller
design pickles itself: :meth:`~throttlelab.controllers.record.DesignRecord.__reduce__`).
"""

from __future__ import annotations

import math
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from .._validate import count

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "MIN_AUTO_CHUNK_SIZE",
    "Executor",
    "ExecutorError",
    "InProcessExecutor",
    "chunk_ranges",
    "in_worker",
]

#: Largest chunk (runs per task) chosen by default: about 5 s of one core's work on the
#: default step scenario, and a few MB of per-run results.
DEFAULT_CHUNK_SIZE = 10_000
#: Smallest chunk chosen by default when a batch is split over several workers.
MIN_AUTO_CHUNK_SIZE = 256

_WORKER = {"active": False}  # this process is a pool worker
_TASK = threading.local()  # this thread runs a Dask task

Progress = Callable[[int, int], None]
OnResult = Callable[[int, Any], None]


class ExecutorError(RuntimeError):
    """An executor cannot be started or lost its workers (the message says why and what to do)."""


def in_worker() -> bool:
    """Whether this code runs inside a pool process or a Dask task of an executor."""
    return _WORKER["active"] or getattr(_TASK, "active", False)


def mark_worker() -> None:
    """Mark this process as a pool worker (for the rest of its life)."""
    _WORKER["active"] = True


def run_as_task(fn: Callable[[Any], Any], item: Any) -> Any:
    """``fn(item)`` with this thread marked as running a task (a Dask task: the worker may
    share its process with a client, e.g. a threaded ``LocalCluster``)."""
    before = getattr(_TASK, "active", False)
    _TASK.active = True
    try:
        return fn(item)
    finally:
        _TASK.active = before


def chunk_ranges(n: int, chunk_size: int | None = None, *, workers: int = 1) -> list[range]:
    """Split runs ``0 .. n-1`` into consecutive ranges (one task each).

    Parameters
    ----------
    n : int
        Number of runs (>= 1).
    chunk_size : int, optional
        Runs per chunk (>= 1). Default: at most :data:`DEFAULT_CHUNK_SIZE`, and small enough
        for about four chunks per worker (but not below :data:`MIN_AUTO_CHUNK_SIZE`).
    workers : int
        Workers of the executor (sizes the default chunks).

    Returns
    -------
    list of range
        Consecutive, non-overlapping ranges covering ``0 .. n-1`` in order.
    """
    n = count(n, "n", minimum=1)
    if chunk_size is None:
        size = DEFAULT_CHUNK_SIZE
        if workers > 1:
            size = min(size, max(MIN_AUTO_CHUNK_SIZE, math.ceil(n / (4 * workers))))
    else:
        size = count(chunk_size, "chunk_size", minimum=1)
    return [range(a, min(a + size, n)) for a in range(0, n, size)]


class Executor(ABC):
    """Runs a module-level function over independent items; results in the items' order.

    Use as a context manager (``with get_executor(...) as ex:``); :meth:`close` releases
    the pool or the Dask client. Attributes: ``kind`` (``"inprocess"``, ``"processes"`` or
    ``"dask"``) and ``workers`` (tasks that can run at the same time).
    """

    kind: str = ""
    workers: int = 1

    @abstractmethod
    def map(
        self,
        fn: Callable[[Any], Any],
        items: Iterable[Any],
        *,
        progress: Progress | None = None,
        on_result: OnResult | None = None,
    ) -> list[Any]:
        """``[fn(item) for item in items]``, run by the executor's workers.

        Parameters
        ----------
        fn : callable
            A module-level (picklable) function of one argument.
        items : iterable
            The arguments (picklable for the process pool and Dask).
        progress : callable(done, total), optional
            Called in this process after each finished task (tasks done, tasks in all).
        on_result : callable(index, result), optional
            Called in this process with each finished task's index and result, in the
            order they finish (e.g. to reduce order-free quantities as they come).

        Returns
        -------
        list
            The results, in the order of ``items``. An exception raised by ``fn`` is
            raised here (the remaining tasks are cancelled).
        """

    def describe(self) -> dict[str, Any]:
        """JSON-ready ``{"kind", "workers"}`` (and the scheduler address for Dask)."""
        return {"kind": self.kind, "workers": self.workers}

    def close(self) -> None:  # noqa: B027 (a no-op unless the executor holds workers)
        """Release the workers (nothing to do in-process)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} kind={self.kind!r} workers={self.workers}>"


def _notify(
    progress: Progress | None,
    on_result: OnResult | None,
    index: int,
    result: Any,
    done: int,
    total: int,
) -> None:
    if on_result is not None:
        on_result(index, result)
    if progress is not None:
        progress(done, total)


class InProcessExecutor(Executor):
    """Runs the tasks one after the other in this process (the default for small jobs)."""

    kind = "inprocess"
    workers = 1

    def map(self, fn, items, *, progress=None, on_result=None):  # noqa: D102 (see Executor)
        items = list(items) if not isinstance(items, Sequence) else items
        out = []
        for k, item in enumerate(items):
            result = fn(item)
            out.append(result)
            _notify(progress, on_result, k, result, k + 1, len(items))
        return out
