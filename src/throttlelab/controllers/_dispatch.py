"""Compiled dispatch from a controller kind code to its ``init``/``step`` implementation.

Adding a controller: give its module a unique ``KIND`` and add one branch to each
function below (and the module to the registry in ``__init__``).
"""

from __future__ import annotations

from numba import njit, prange

from . import lti, open_loop, smc

_OPEN, _LTI = open_loop.KIND, lti.KIND
_open_init, _open_step = open_loop.init, open_loop.step
_lti_init, _lti_step = lti.init, lti.step
_SMC = smc.KIND
_smc_init, _smc_step = smc.init, smc.step


@njit(cache=True, inline="always")
def controller_init(kind, p, x, ref, angle, current):
    """Initialise the state ``x`` of a controller of kind ``kind``."""
    if kind == _LTI:
        _lti_init(p, x, ref, angle, current)
    elif kind == _SMC:
        _smc_init(p, x, ref, angle, current)
    else:
        _open_init(p, x, ref, angle, current)


@njit(cache=True, inline="always")
def controller_step(kind, p, x, ref, angle, current, t):
    """One sample of a controller of kind ``kind``: returns the voltage [V]."""
    if kind == _LTI:
        return _lti_step(p, x, ref, angle, current, t)
    if kind == _SMC:
        return _smc_step(p, x, ref, angle, current, t)
    return _open_step(p, x, ref, angle, current, t)


@njit(cache=True, parallel=True)
def controller_step_batch(kind, p, states, ref, angle, current, t):
    """One sample of N loops sharing a design: states (N, n) updated in place."""
    n = states.shape[0]
    out = ref.copy()
    for k in prange(n):
        out[k] = controller_step(kind, p, states[k], ref[k], angle[k], current[k], t)
    return out
