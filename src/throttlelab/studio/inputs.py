"""The studio's input fields: the design controls and the Monte Carlo settings, checked
against the command line's ranges before they reach the design.

Every number typed or stepped in the page goes through one check here: the range of the
CLI option it stands for (:data:`throttlelab.option_limits.OPTION_LIMITS`, the same table
``throttlelab design --settling-time`` is checked against), a number at all (an emptied
box sends nothing the design can use), and, for the Monte Carlo runs, the page's own cap
(:data:`MAX_PAGE_RUNS`). A refused value leaves the design as it was; the page shows the
reason beside the field and puts the field back to the value in force. An accepted value
is rounded to 12 significant digits (:func:`tidy`), so that the float noise of a slider's
arrow steps (0.13499999999999998) reaches neither the design nor the CLI commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..option_limits import OPTION_LIMITS

__all__ = [
    "CONTROLS",
    "MAX_PAGE_RUNS",
    "Control",
    "check_runs",
    "check_sigma",
    "tidy",
]

#: most Monte Carlo runs of one envelope in the page (about 25 MB of traces and a few
#: seconds on two cores); ``throttlelab montecarlo --n`` takes more
MAX_PAGE_RUNS = 100_000
#: significant digits an accepted value keeps (a slider step's float noise is below)
DIGITS = 12


def tidy(value: float) -> float:
    """``value`` rounded to :data:`DIGITS` significant digits (0.13499999999999998 -> 0.135)."""
    return float(f"{float(value):.{DIGITS}g}")


def _number(name: str, value: Any) -> tuple[float | None, str | None]:
    """(value as float, None) or (None, why it is not a finite number)."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None, f"{name}: the box is empty; enter a number"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None, f"{name}: {value!r} is not a number"
    if not math.isfinite(x):
        return None, f"{name}: must be a finite number, got {value!r}"
    return x, None


def _in_range(name: str, option: str, x: float) -> str | None:
    lim = OPTION_LIMITS[option]
    ok_low = x > lim.low if lim.open_low else x >= lim.low
    if not (ok_low and x <= lim.high):
        return f"{name}: {x:g} is outside the accepted range {lim.text()}"
    return None


@dataclass(frozen=True)
class Control:
    """One design control: a :class:`DesignSpec` field, its CLI option and slider range.

    Attributes
    ----------
    field : str
        The ``DesignSpec`` field (``settling_time_s``, ...).
    option : str
        The command-line option's destination (``settling_time``; ``--settling-time``).
    label, unit : str
        Shown beside the slider.
    start, end, step : float
        Slider range (a sub-range of the option's accepted range; the field beside the
        slider accepts the whole range of :data:`OPTION_LIMITS`).
    """

    field: str
    option: str
    label: str
    unit: str
    start: float
    end: float
    step: float

    @property
    def flag(self) -> str:
        """The command-line flag (``--settling-time``)."""
        return "--" + self.option.replace("_", "-")

    def check(self, value: Any) -> str | None:
        """The CLI's range check of ``value``; the message names the field, or None."""
        x, why = _number(self.field, value)
        if why or x is None:
            return why
        return _in_range(self.field, self.option, x)


CONTROLS: dict[str, Control] = {c.field: c for c in (
    Control("settling_time_s", "settling_time", "settling time", "s", 0.01, 2.0, 0.005),
    Control("sample_time_s", "sample_time", "sample time", "s", 1e-4, 0.01, 1e-4),
    Control("pole_ratio", "pole_ratio", "pole ratio", "-", 1.5, 100.0, 0.5),
    Control("observer_settling_time_s", "observer_settling_time", "observer settling time",
            "s", 0.001, 0.2, 0.001),
    Control("boundary_layer", "boundary_layer", "boundary layer", "rad", 0.001, 0.5, 0.001),
    Control("switching_gain_V", "switching_gain", "switching gain", "V or V/s", 1.0, 2000.0,
            1.0),
    Control("dither_amplitude_V", "dither_amplitude", "dither amplitude", "V", 0.0, 5.0, 0.1),
    Control("dither_frequency_Hz", "dither_frequency", "dither frequency", "Hz", 0.0, 450.0,
            5.0),
)}  # fmt: skip


def check_runs(value: Any) -> tuple[int | None, str | None]:
    """The Monte Carlo runs as typed: ``(n, None)`` or ``(None, why not)``.

    The range of ``throttlelab montecarlo --n`` (a whole number >= 1), and at most
    :data:`MAX_PAGE_RUNS` in the page.
    """
    x, why = _number("runs", value)
    if why or x is None:
        return None, why
    if x != int(x):
        return None, f"runs: {x:g} is not a whole number"
    why = _in_range("runs", "n", x)
    if why:
        return None, why
    if x > MAX_PAGE_RUNS:
        return None, (
            f"runs: {x:g} is more than the page runs ({MAX_PAGE_RUNS}); "
            "use throttlelab montecarlo --n for more"
        )
    return int(x), None


def check_sigma(value: Any) -> tuple[float | None, str | None]:
    """The Monte Carlo sigma: ``(sigma, None)`` or ``(None, why not)`` (``--sigma``'s range)."""
    x, why = _number("sigma", value)
    if why or x is None:
        return None, why
    why = _in_range("sigma", "sigma", x)
    return (None, why) if why else (tidy(x), None)
