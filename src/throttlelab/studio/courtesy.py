"""The live lane gives way to a job the user started and waits for (issue 29, item 8).

The ``live`` lane computes the Monte Carlo envelope of every change in the background
(200 runs by default, up to a million on request); the ``jobs`` lane runs what the user
asked for and waits on (a fit of uploaded logs, the tolerated-sigma search, the
comparison report). Both use numba's threads, so on a 2-core machine a running envelope
took half the cores or more from a fit, which ran far slower than the same fit from the
command line. Now the engine counts the user's jobs in flight in one shared counter
(:func:`set_counter`, :func:`job_started`, :func:`job_finished`), and the envelope's
``progress`` callback (:func:`give_way`), called after every block of runs, sleeps while
that counter is above zero: the envelope pauses at its next block boundary and resumes
where it was when the job is done. Its result is unchanged (the runs are drawn from
``(seed, run index)``, whatever the blocks and pauses).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

__all__ = ["POLL_S", "give_way", "job_finished", "job_started", "jobs_waiting", "set_counter"]

#: how often a paused envelope looks whether the user's job is done [s]
POLL_S = 0.05

#: the shared count of user jobs in flight (a ``multiprocessing.Value('i')`` in a lane or
#: the server; None: nothing to give way to)
_COUNTER: Any = None


def set_counter(counter: Any) -> None:
    """Use ``counter`` (a shared integer with ``.value`` and ``.get_lock()``) here."""
    global _COUNTER
    _COUNTER = counter


def jobs_waiting() -> int:
    """The number of user jobs in flight (0 without a counter)."""
    return 0 if _COUNTER is None else int(_COUNTER.value)


def _add(delta: int) -> None:
    if _COUNTER is not None:
        with _COUNTER.get_lock():
            _COUNTER.value = max(0, _COUNTER.value + delta)


def job_started() -> None:
    """A user's job was submitted (the envelope pauses at its next block)."""
    _add(1)


def job_finished() -> None:
    """A user's job returned (or failed): the envelope resumes when none is left."""
    _add(-1)


def give_way(*, sleep: Callable[[float], None] = time.sleep, poll_s: float = POLL_S) -> float:
    """Wait while a user's job is in flight; the time waited [s].

    Parameters
    ----------
    sleep : callable(seconds), keyword-only
        How to wait (tests count the calls instead of sleeping).
    poll_s : float, keyword-only
        Seconds between two looks at the counter.
    """
    waited = 0.0
    while jobs_waiting() > 0:
        sleep(poll_s)
        waited += poll_s
    return waited
