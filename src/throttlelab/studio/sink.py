"""Where the studio's long calls report progress in this process.

A worker lane sets the sink to its progress queue's ``put`` (:mod:`.engine`); the inline
engine of tests and scripts sets it to its own recorder. :func:`lane_reporter` gives the
API calls of :mod:`.compute` a ``progress`` callback that reports there, without
:mod:`.compute` importing the engine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["lane_reporter", "set_sink"]

#: where :func:`lane_reporter` sends progress in this process (a queue's ``put`` in a
#: worker, the inline engine's recorder in the calling process)
_SINK: Callable[[tuple], None] | None = None


def set_sink(sink: Callable[[tuple], None] | None) -> None:
    """Send this process's progress reports to ``sink`` (``None``: nowhere)."""
    global _SINK
    _SINK = sink


def lane_reporter(token: str) -> Callable[..., None] | None:
    """A ``progress(done, total, item=...)`` callback that reports under ``token`` (None
    when this process has no engine to report to)."""
    sink = _SINK
    if sink is None:
        return None

    def report(done: int, total: int, item: str | None = None, **_: Any) -> None:
        sink((token, int(done), int(total), None if item is None else str(item)))

    return report
