"""The accepted ranges of the numeric options: one table for the command line and the studio.

:data:`OPTION_LIMITS` maps an option's name (its argparse destination, e.g.
``settling_time``) to a :class:`Limit`; the command line's parser checks each value against
it (:mod:`throttlelab.cli._limits`), the studio checks what is typed in its fields against
the same entry, and ``docs/inputs.md`` lists it. Standard library only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["OPTION_LIMITS", "Limit"]


@dataclass(frozen=True)
class Limit:
    """Accepted range of a numeric option: ``low .. high`` (``low`` excluded if ``open_low``)."""

    low: float
    high: float
    unit: str = ""
    integer: bool = False
    open_low: bool = False
    note: str = ""

    def text(self) -> str:
        """The range as shown in ``--help`` and the messages, e.g. ``0 < S <= 60 s``."""
        unit = f" {self.unit}" if self.unit else ""
        low = _fmt(self.low)
        if self.open_low:
            return f"> {low} and <= {_fmt(self.high)}{unit}"
        return f"{low} .. {_fmt(self.high)}{unit}"


def _fmt(x: float) -> str:
    if x == 2**63 - 1:
        return "2**63-1"
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))  # pi/2 exactly, not 1.5708


#: option destination -> accepted range (the commands share one range per option)
OPTION_LIMITS: dict[str, Limit] = {
    "seed": Limit(0, 2**63 - 1, integer=True),
    "substeps": Limit(1, 1000, integer=True, note="plant sub-steps per sample"),
    "duration": Limit(0.0, 1e6, "s", open_low=True,
                      note="also limited by memory: duration / sample time samples"),
    "sample_time": Limit(1e-5, 0.1, "s"),
    "settling_time": Limit(1e-3, 60.0, "s"),
    "observer_settling_time": Limit(1e-4, 60.0, "s"),
    "pole_ratio": Limit(1.0, 1000.0, open_low=True),
    "boundary_layer": Limit(0.0, 1.6, "rad", open_low=True),
    "switching_gain": Limit(0.0, 1e5, "V or V/s", open_low=True),
    "dither_amplitude": Limit(0.0, 1000.0, "V", note="and at most the supply v_max"),
    "dither_frequency": Limit(0.0, 1e6, "Hz", note="and below the Nyquist limit 1 / (2 h)"),
    "sigma": Limit(0.0, 1.0, note="relative; above 0.5 many draws are clipped"),
    "n": Limit(1, 10**12, integer=True, note="also limited by memory (about 256 B per run)"),
    "noise": Limit(0.0, 1.0, "V"),
    "angle": Limit(0.0, 0.5 * math.pi, "rad"),
    "flow": Limit(0.0, 100.0, "kg/s"),
    "p_up": Limit(0.0, 1e7, "Pa", open_low=True),
    "p_down": Limit(0.0, 1e7, "Pa", open_low=True, note="and below --p-up"),
    "T_up": Limit(100.0, 2000.0, "K"),
    "step_size": Limit(1e-6, 0.1, "s", note="default communication step of the plant FMU"),
    "friction_scale": Limit(0.0, 100.0, note="factor on static and Coulomb friction (sweep)"),
    "workers": Limit(1, 4096, integer=True, note="local worker processes (capped by the tasks)"),
    "max_points": Limit(1, 10**7, integer=True,
                        note="grid points a sweep may have (also limited by memory)"),
    "chunk_size": Limit(1, 10**7, integer=True,
                        note="runs per task; memory per worker about 330 B per run"),
    "wait": Limit(0.0, 86400.0, "s", open_low=True,
                  note="how long the rig host waits for the ECU's first status"),
    "rest": Limit(0.0, 3600.0, "s", note="0 V between the rig's experiments"),
}  # fmt: skip
