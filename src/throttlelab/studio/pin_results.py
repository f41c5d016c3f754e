"""The results a pin keeps beside its step: margins with Bode data, and the Monte Carlo envelope.

A :class:`~.state.Pin` holds the design and its step outcome (whose pole-zero map and root
locus come with it); the Bode, Nyquist, margins and envelope views of a pin need the
design's robustness and envelope results too. They are kept here by pin key, taken from
the session's results when the design is pinned or, for a pin made before they arrived,
when they arrive for that same design; a pin restored from a session gets them computed
for its own design (:meth:`PinResults.put`); a pin that is removed drops them
(:meth:`PinResults.prune`). Pure Python: no Panel, no Bokeh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["PinResult", "PinResults"]


@dataclass(frozen=True)
class PinResult:
    """What one pin keeps beside its step.

    Attributes
    ----------
    robustness : RobustnessOutcome or None
        Margins and Bode data of the pinned design (None: not known).
    envelope : MonteCarloResult or None
        Its Monte Carlo envelope of the design step (None: not known).
    """

    robustness: Any = None
    envelope: Any = None


class PinResults:
    """The :class:`PinResult` of each pin, by pin key."""

    def __init__(self) -> None:
        self._by_key: dict[int, PinResult] = {}

    def get(self, key: int) -> PinResult:
        """The results kept for pin ``key`` (empty if none)."""
        return self._by_key.get(key, PinResult())

    def capture(self, key: int, results: dict[str, Any]) -> PinResult:
        """Keep, for pin ``key``, the session's current ``robustness`` and ``envelope``
        results (each only if it is a valid result: no ``error``, not a message)."""
        old = self.get(key)
        rob, env = results.get("robustness"), results.get("envelope")
        rob = rob if rob is not None and not getattr(rob, "error", None) else old.robustness
        env = env if env is not None and not isinstance(env, str) else old.envelope
        self._by_key[key] = PinResult(rob, env)
        return self._by_key[key]

    def put(self, key: int, *, robustness: Any = None, envelope: Any = None) -> PinResult:
        """Keep, for pin ``key``, results computed for its design (a restored pin); a
        result that is None, failed (``error``) or a message leaves what was kept."""
        old = self.get(key)
        if robustness is None or getattr(robustness, "error", None):
            robustness = old.robustness
        if envelope is None or isinstance(envelope, str):
            envelope = old.envelope
        self._by_key[key] = PinResult(robustness, envelope)
        return self._by_key[key]

    def fill(self, pins, design, results: dict[str, Any]) -> bool:
        """Give the pins of ``design`` (the current one) the results they still lack;
        True if any pin got one."""
        changed = False
        for p in pins:
            if p.design != design:
                continue
            old = self.get(p.key)
            if old.robustness is None or old.envelope is None:
                new = self.capture(p.key, results)
                changed = changed or new != old
        return changed

    def prune(self, keys) -> None:
        """Drop the results of the pins not in ``keys`` (removed)."""
        keep = set(keys)
        self._by_key = {k: v for k, v in self._by_key.items() if k in keep}
