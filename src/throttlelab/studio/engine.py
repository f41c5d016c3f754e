"""The worker processes that run the studio's API calls (:mod:`.compute`).

The compiled kernels hold the interpreter lock, so the server never runs them: three
spawned single-process lanes do. ``fast`` runs the step responses after a slider change,
``live`` margins, limit cycles and the Monte Carlo envelope, ``jobs`` what is long and on
request (tolerated sigma, identification, the comparison report). The ``live`` lane runs at
a lower CPU priority (:data:`LANE_NICE`), so on a small machine the step after a slider
change, the server's event loop and a job the user waits for get the cores first while an
envelope is in flight; and the envelope gives way to a user's job altogether: it pauses at
its next block of runs while a ``jobs`` call is in flight (:mod:`.courtesy`, a counter
shared by the lanes), so that a fit started in the page runs about as fast as the same
fit from the command line (``benchmarks/bench_studio_fit.py``). Every lane starts with one
BLAS thread, and the ``fast`` lane with one numba thread too (:data:`LANE_ENV`), so that
the lanes do not oversubscribe the cores (the ``live`` lane's threads sleep while a job's
run). Each lane
loads (or, the first time, compiles) the kernels once at start-up (:func:`warm_up`); the
page shows "Warming up" until every lane is ready.

Progress of a long call (identify's residual evaluations) comes back through one queue
shared by the lanes, tagged with the token the page gave the call
(:func:`lane_reporter`, :meth:`Engine.progress`).
"""

from __future__ import annotations

import asyncio
import functools
import multiprocessing
import os
import queue
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from ..executor.pool import SINGLE_THREAD_ENV, spawn_environment
from . import courtesy
from .sink import lane_reporter, set_sink

__all__ = ["LANE_ENV", "LANE_NICE", "USER_LANE", "Engine", "lane_reporter", "warm_up"]

#: niceness added to each lane's process (0: the server's priority). A job the user started
#: and waits for runs at the server's priority, as the same command would from a shell
#: (at +4 behind the envelope's threads a fit in the page once took 410 s, 15 s in the CLI)
LANE_NICE = {"fast": 0, "live": 2, "jobs": 0}
#: the lane whose calls the user waits for: the envelope gives way to them (:mod:`.courtesy`)
USER_LANE = "jobs"
#: one BLAS/OpenMP thread: the designs' small matrices (a 4 x 4 ``expm``) run about ten
#: times slower on a BLAS thread pool when the cores are busy
_ONE_BLAS_THREAD = {k: v for k, v in SINGLE_THREAD_ENV.items() if k != "NUMBA_NUM_THREADS"}
#: environment each lane's process starts with: the step lane is single-threaded
#: throughout (one core for the step after a slider change), the other lanes keep numba's
#: threads for their Monte Carlo batches
LANE_ENV = {"fast": SINGLE_THREAD_ENV, "live": _ONE_BLAS_THREAD, "jobs": _ONE_BLAS_THREAD}


def _watch_parent(parent: int) -> None:
    """Exit this worker when the server that started it is gone (killed, not shut down)."""
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(0)


def _init_lane(nice: int, sink: Any, jobs: Any = None) -> None:
    """Worker start: lower the priority, keep the progress queue and the count of the
    user's jobs in flight, follow the server."""
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    if nice:
        try:
            os.nice(nice)
        except OSError:  # not permitted: stay at the server's priority
            pass
    set_sink(sink.put)
    courtesy.set_counter(jobs)


def warm_up() -> float:
    """Load (or compile, the first time) every kernel the studio runs; its wall time [s]."""
    from ..params import default_params
    from . import compute

    t0 = time.perf_counter()
    p = default_params()
    compute.run_step(p, "pi", {"settling_time_s": 0.4, "sample_time_s": 1e-3})
    compute.run_step(p, "smc-boundary", {"settling_time_s": 0.1, "sample_time_s": 1e-3})
    compute.run_envelope(p, "pi", {"settling_time_s": 0.4, "sample_time_s": 1e-3}, sigma=0.1, n=4)
    return time.perf_counter() - t0


class Engine:
    """Runs the studio's calls: in spawned worker processes, or inline (tests, scripts).

    Parameters
    ----------
    workers : bool, keyword-only
        True: one spawned process per lane (``fast``, ``live``, ``jobs``); False: run each
        call in the calling thread (for tests without a server).
    """

    LANES = ("fast", "live", "jobs")

    def __init__(self, *, workers: bool = True) -> None:
        self.workers = workers
        self._pools: dict[str, ProcessPoolExecutor] = {}
        self._progress: dict[str, tuple[int, int, str | None]] = {}
        self._queue: Any = None
        #: user jobs in flight (shared with the lanes: the envelope gives way to them)
        self.jobs_in_flight: Any = None
        if workers:
            ctx = multiprocessing.get_context("spawn")
            self._queue = ctx.Queue()
            self.jobs_in_flight = ctx.Value("i", 0)
            courtesy.set_counter(self.jobs_in_flight)
            for lane in self.LANES:
                with spawn_environment(LANE_ENV[lane]):
                    self._pools[lane] = ProcessPoolExecutor(
                        1,
                        mp_context=ctx,
                        initializer=_init_lane,
                        initargs=(LANE_NICE[lane], self._queue, self.jobs_in_flight),
                    )
                    self._pools[lane].submit(os.getpid)  # spawns the lane's process now
        else:
            set_sink(self._record)
        self.warm: Future | None = None

    def _record(self, item: tuple) -> None:
        token, done, total, label = item
        self._progress[token] = (done, total, label)

    def progress(self, token: str) -> tuple[int, int, str | None] | None:
        """The latest ``(done, total, item)`` reported under ``token`` (None: nothing yet)."""
        if self._queue is not None:
            while True:
                try:
                    self._record(self._queue.get_nowait())
                except (queue.Empty, OSError, ValueError):
                    break
        return self._progress.get(token)

    def start_warm_up(self) -> Future:
        """Warm every lane (kernels loaded or compiled once); done when all lanes are."""
        done: Future = Future()
        if not self.workers:
            done.set_result(warm_up())
            self.warm = done
            return done
        futures = [pool.submit(warm_up) for pool in self._pools.values()]
        remaining = [len(futures)]

        def finished(f: Future) -> None:
            remaining[0] -= 1
            if f.exception() is not None and not done.done():
                done.set_exception(f.exception())
            elif remaining[0] == 0 and not done.done():
                done.set_result(max(g.result() for g in futures))

        for f in futures:
            f.add_done_callback(finished)
        self.warm = done
        return done

    async def run(self, lane: str, fn, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn(*args, **kwargs)`` on ``lane`` without blocking the event loop."""
        if not self.workers:
            return fn(*args, **kwargs)
        return await asyncio.wrap_future(self._submit(lane, fn, *args, **kwargs))

    def call(self, lane: str, fn, *args: Any, **kwargs: Any) -> Any:
        """Run ``fn`` on ``lane`` and wait for it (blocking; scripts, tests, downloads)."""
        if not self.workers:
            return fn(*args, **kwargs)
        return self._submit(lane, fn, *args, **kwargs).result()

    def _submit(self, lane: str, fn, *args: Any, **kwargs: Any) -> Future:
        """Submit to ``lane``; a user's job is counted while in flight (:mod:`.courtesy`)."""
        if lane != USER_LANE:
            return self._pools[lane].submit(functools.partial(fn, *args, **kwargs))
        courtesy.job_started()
        try:
            future = self._pools[lane].submit(functools.partial(fn, *args, **kwargs))
        except BaseException:
            courtesy.job_finished()
            raise
        future.add_done_callback(lambda _f: courtesy.job_finished())
        return future

    def shutdown(self) -> None:
        """Stop the worker processes (running calls are abandoned)."""
        for pool in self._pools.values():
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in processes:  # a lane busy with a long call would outlive the server
                proc.terminate()
        self._pools = {}
        if self._queue is not None:
            self._queue.close()
            self._queue = None
