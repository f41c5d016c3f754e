"""The Dask executor: the tasks run on a ``dask.distributed`` cluster.

:class:`DaskExecutor` connects a ``distributed.Client`` to a running scheduler
(``tcp://HOST:PORT``) once :func:`~throttlelab.executor.address.greet` has checked the
address and read the scheduler's greeting within the timeout (default
:data:`CONNECT_TIMEOUT_S`; a silent port, an HTTP server or the dashboard is named as
such), so an unreachable or wrong scheduler gives an
:class:`~throttlelab.executor.base.ExecutorError` within seconds instead of a hang, and so
does a scheduler without workers
(:data:`WORKER_WAIT_S`). Dask is imported here only, when a cluster is asked for; without
it the error says ``pip install -e ".[distributed]"``.

Each item is one Dask task (``pure=False``: a rerun computes it again). When a worker dies
(killed, out of memory) the scheduler gives its unfinished tasks to the other workers;
each task computes a fixed function of its item, so the results are the same. The results
come back in the order of the items. Workers need the same throttlelab, numpy and numba as
this process (checked on connecting: a mismatch is an error, since it could change the
numbers).
"""

from __future__ import annotations

import uuid
from collections.abc import Callable
from typing import Any

from .address import greet
from .base import Executor, ExecutorError, _notify, run_as_task

__all__ = ["CONNECT_TIMEOUT_S", "WORKER_WAIT_S", "DaskExecutor", "INSTALL_HINT"]

#: Seconds to wait for the scheduler to answer.
CONNECT_TIMEOUT_S = 5.0
#: Seconds to wait for at least one worker to join the scheduler.
WORKER_WAIT_S = 30.0
INSTALL_HINT = 'Dask is not installed: pip install -e ".[distributed]"'


def _run_task(fn: Callable[[Any], Any], item: Any) -> Any:
    """A Dask task: ``fn(item)``, marked as running in a worker (no nested executors)."""
    return run_as_task(fn, item)


def _versions() -> dict[str, str]:
    import numba
    import numpy

    from .. import __version__

    return {"throttlelab": __version__, "numpy": numpy.__version__, "numba": numba.__version__}


class DaskExecutor(Executor):
    """Runs the tasks on the Dask cluster whose scheduler listens at ``address``.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://127.0.0.1:8786``.
    timeout_s : float
        Seconds to wait for the scheduler to answer.
    worker_wait_s : float
        Seconds to wait for a first worker.

    Attributes
    ----------
    client : distributed.Client
        The connected client (closed by :meth:`close`).
    workers : int
        Worker threads of the cluster when connected (tasks that can run at once).
    """

    kind = "dask"

    def __init__(
        self,
        address: str,
        *,
        timeout_s: float = CONNECT_TIMEOUT_S,
        worker_wait_s: float = WORKER_WAIT_S,
    ) -> None:
        try:
            import distributed
        except ImportError:
            raise ExecutorError(INSTALL_HINT) from None
        self.address = address
        self._distributed = distributed
        greet(address, timeout_s=timeout_s)  # a Dask scheduler answers, within the timeout
        try:
            self.client = distributed.Client(address, timeout=f"{timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            if isinstance(exc, TimeoutError) and not str(exc).strip():
                reason = (
                    f"it greeted but did not register this client within {timeout_s:g} "
                    "s: a stalled scheduler?"
                )
            raise ExecutorError(f"cannot reach the Dask scheduler ({reason})") from None
        try:
            try:
                self.client.wait_for_workers(1, timeout=worker_wait_s)
            except (TimeoutError, OSError):
                raise ExecutorError(
                    f"the Dask scheduler has no workers after {worker_wait_s:g} s "
                    "(start some: dask worker ADDRESS)"
                ) from None
            self._check_versions()
            self.workers = max(1, sum(self.client.nthreads().values()))
        except BaseException:
            self.client.close()
            raise

    def _check_versions(self) -> None:
        mine = _versions()
        for worker, theirs in self.client.run(_versions).items():
            if theirs != mine:
                raise ExecutorError(
                    f"Dask worker {worker} runs {theirs}, this process {mine}: install the "
                    "same versions (the numbers could differ)"
                )

    def describe(self) -> dict[str, Any]:
        """JSON-ready ``{"kind", "workers", "scheduler"}``."""
        return {**super().describe(), "scheduler": self.address}

    def map(self, fn, items, *, progress=None, on_result=None):  # noqa: D102 (see Executor)
        items = list(items)
        if not items:
            return []
        token = uuid.uuid4().hex[:12]
        name = getattr(fn, "__name__", "task")
        keys = [f"throttlelab-{name}-{token}-{k}" for k in range(len(items))]
        futures = self.client.map(_run_task, [fn] * len(items), items, key=keys, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        out: list = [None] * len(items)
        try:
            done_count = 0
            finished = self._distributed.as_completed(
                futures, loop=self.client.loop, with_results=True
            )
            try:
                for future, result in finished:
                    k = index[future.key]
                    out[k] = result
                    done_count += 1
                    future.release()
                    _notify(progress, on_result, k, result, done_count, len(items))
            except self._distributed.KilledWorker as exc:
                raise ExecutorError(
                    f"a Dask task was lost with its worker too many times ({exc}); smaller "
                    "chunks (--chunk-size) need less memory per worker"
                ) from None
            return out
        except BaseException:
            self.client.cancel(futures)
            raise

    def close(self) -> None:
        """Close the client (the cluster keeps running)."""
        self.client.close()
