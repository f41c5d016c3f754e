"""Compiled kernel of the open-loop voltage source (kind 0): ``v = sat(ref)``.

The demand channel carries the armature voltage [V] instead of an angle (identification
experiments, plant tests). No state; the parameter vector holds only the supply limit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from ... import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)

__all__ = [
    "KIND",
    "N_PARAMS",
    "N_STATES",
    "PARAM_NAMES",
    "PARAM_NOTES",
    "P_VMAX",
    "REF_DOC",
    "init",
    "needs_current",
    "param_unit_ratios",
    "step",
]

#: Dispatch code of this kernel (``ControllerDesign.kind``).
KIND = 0

#: Parameter vector: the supply limit [V].
P_VMAX = 0
N_PARAMS = 1
PARAM_NAMES = ("v_max [V]",)
#: No state.
N_STATES = 0

#: What the demand input means (for the generated C's usage note).
REF_DOC = "position demand [rad] (open loop: the voltage [V])"
#: Extra notes on parameters for the generated C (index -> text).
PARAM_NOTES: dict[int, str] = {}


@njit(cache=True, inline="always")
def init(p, x, ref, angle, current):
    pass


@njit(cache=True, inline="always")
def step(p, x, ref, angle, current, t):
    return min(max(ref, -p[P_VMAX]), p[P_VMAX])


def needs_current(p: np.ndarray) -> bool:
    """Whether the output depends on the measured current: never for the voltage source."""
    return False


def param_unit_ratios(p: np.ndarray, state_units: Sequence[str]) -> dict[int, tuple[str, str]]:
    """Units of parameters whose names carry none: every name here carries its unit."""
    return {}
