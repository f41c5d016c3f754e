"""The local process pool: one single-threaded worker process per core of this machine.

Each worker is a fresh interpreter (``spawn``, never ``fork``: numba's thread pool does
not survive a fork) started with ``NUMBA_NUM_THREADS=1`` (and one BLAS/OpenMP thread) in
its environment, so the variable is set before numba loads there and every compiled
kernel in a worker runs on one thread: two workers on two cores do not compete for them.
The variables are set in this process's environment only while the workers are spawned
(under a lock), then restored. Kernels load from numba's on-disk cache (about 5 s per
worker when the cache is warm, paid once per pool; the pool is reused for every ``map``).

A worker that dies (killed, out of memory) breaks the pool: :meth:`ProcessPool.map`
raises :class:`~throttlelab.executor.base.ExecutorError` saying so; the Dask executor
reschedules such tasks instead (:mod:`~throttlelab.executor.cluster`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
from collections.abc import Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures import ProcessPoolExecutor as _Pool
from concurrent.futures.process import BrokenProcessPool

from .._validate import count
from .base import Executor, ExecutorError, _notify, mark_worker

__all__ = ["SINGLE_THREAD_ENV", "ProcessPool", "local_cores", "spawn_environment"]

#: Environment of every pool worker (set before numba, numpy's BLAS or OpenMP load there).
SINGLE_THREAD_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
_SPAWN_LOCK = threading.Lock()


@contextlib.contextmanager
def spawn_environment(env: Mapping[str, str]) -> Iterator[None]:
    """Set ``env`` in this process's environment while child processes are spawned in the
    block (their interpreters start with it), then restore it; one block at a time."""
    with _SPAWN_LOCK:
        saved = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            yield
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def local_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _init_worker() -> None:
    import atexit
    import gc
    import sys

    mark_worker()
    os.environ.update(SINGLE_THREAD_ENV)
    # At exit the interpreter's last garbage collections walk the whole heap (numba,
    # LLVM, scipy, matplotlib and the task's arrays): 1.7-2.4 s of a worker's exit,
    # which the pool's close waits for. Frozen objects are skipped by those passes
    # (freed by reference counting and with the process as before); atexit callbacks run
    # after the pool's threads are joined and before the collections.
    atexit.register(gc.freeze)

    if "numba" in sys.modules:  # loaded by the parent's __main__ before this initializer
        sys.modules["numba"].set_num_threads(1)


def _ready() -> int:
    """Warm-up task: import the simulator (numba and the kernels' declarations); the pid."""
    from .. import simulator  # noqa: F401

    return os.getpid()


class ProcessPool(Executor):
    """A pool of ``workers`` single-threaded worker processes on this machine.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).
    """

    kind = "processes"

    def __init__(self, workers: int) -> None:
        self.workers = workers = count(workers, "workers", minimum=1)
        ctx = multiprocessing.get_context("spawn")
        with spawn_environment(SINGLE_THREAD_ENV):
            self._pool = _Pool(max_workers=workers, mp_context=ctx, initializer=_init_worker)
            # one task per worker spawns every worker now, with this environment
            warm = [self._pool.submit(_ready) for _ in range(workers)]
        try:
            for f in warm:
                f.result()
            pids = [p.pid for p in self._pool._processes.values()]
            #: process ids of the workers (one warm-up task may have run on another worker)
            self.pids = sorted(pid for pid in pids if pid is not None)
            if len(self.pids) != len(pids):  # a process object never started
                raise BrokenProcessPool("a worker has no process id")
        except BrokenProcessPool as exc:
            self._pool.shutdown(wait=False, cancel_futures=True)
            raise ExecutorError(f"the local process pool could not start ({exc})") from None

    def map(self, fn, items, *, progress=None, on_result=None):  # noqa: D102 (see Executor)
        items = list(items)
        futures: dict[Future, int] = {}
        try:
            for k, item in enumerate(items):
                futures[self._pool.submit(fn, item)] = k
            out: list = [None] * len(items)
            pending = set(futures)
            done_count = 0
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=futures.__getitem__):
                    k = futures[f]
                    out[k] = f.result()
                    done_count += 1
                    _notify(progress, on_result, k, out[k], done_count, len(items))
            return out
        except BrokenProcessPool:
            raise ExecutorError(
                "a worker process of the local pool died (killed or out of memory?); the "
                "local pool does not reschedule its tasks: rerun, use smaller chunks "
                "(--chunk-size) or a Dask cluster (--scheduler), which does"
            ) from None
        except BaseException:
            for f in futures:
                f.cancel()
            raise

    def close(self) -> None:
        """Stop the worker processes (waiting for the running tasks)."""
        self._pool.shutdown(wait=True, cancel_futures=True)
