"""Open-loop voltage source (id ``open-loop``): the demand channel is the voltage.

For identification experiments and plant tests: ``v = sat(ref)`` where ``ref`` carries the
armature voltage [V] instead of an angle. It has no state and no design freedom.
"""

from __future__ import annotations

import numpy as np

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .kernels.open_loop import KIND, P_VMAX, PARAM_NAMES, init, step
from .record import DesignRecord

__all__ = ["INFO", "KIND", "PARAM_NAMES", "design", "init", "step"]


def _vector(v_max: float) -> np.ndarray:
    p = np.zeros(len(PARAM_NAMES))
    p[P_VMAX] = v_max
    return p


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """The voltage source for ``params`` (the supply limit is its only parameter)."""
    return ControllerDesign(
        id="open-loop",
        kind=KIND,
        params=_vector(params.v_max),
        param_names=PARAM_NAMES,
        state_names=(),
        spec=spec,
        record=DesignRecord(placement="none", model_order=0),
    )


INFO = ControllerInfo.listed("open-loop", design)
