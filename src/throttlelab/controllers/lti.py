"""The discrete linear controller shared by every linear controller: packing and unpacking.

Every linear structure of the comparison (P, PI, IPD, DPI, PID, state feedback with or
without integrator and observer, OBRC, polynomial controllers, precompensators) is one
discrete state-space system with three measured inputs ``m = [ref, angle, current]`` and
the applied voltage fed back to its own state (observers and anti-windup need it)::

    u[k]   = u0 + C x[k] + D m[k] + dither(t_k)
    v[k]   = sat(u[k])                       (+/- v_max)
    x[k+1] = A x[k] + B m[k] + E v[k]

``u0`` is a constant feed-forward (the spring pre-load, for ``dpi-ff``). Integrator
anti-windup by conditional integration: if state ``aw`` is an integrator and the output is
saturated, its update is skipped whenever it would push ``u`` further into the limit.
Dither ``a sin(2 pi f t)`` is added before the limit. The state vector holds the n states
followed by n scratch slots (the update needs the old state while it writes the new one,
and the kernel must not allocate).

The compiled kernel (``init``/``step``) and the layout of its parameter vector (the header
``n, v_max, u0, aw, dither_amplitude, dither_frequency, h``, then ``A`` (n*n, row-major),
``B`` (n*3), ``E`` (n), ``C`` (n), ``D`` (3)) live in :mod:`.kernels.lti`, whose named
constants are used here. :func:`lti_design` builds a :class:`ControllerDesign` from the
matrices and :func:`lti_matrices` unpacks them again (for analysis and code generation).
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np

from .base import ControllerDesign, DesignError, DesignSpec
from .kernels.lti import (
    HEADER,
    INPUT_NAMES,
    KIND,
    N_INPUTS,
    P_AW,
    P_DITHER_AMPLITUDE,
    P_DITHER_FREQUENCY,
    P_H,
    P_N,
    P_U0,
    P_VMAX,
    block_offsets,
    init,
    step,
)
from .record import DesignRecord

__all__ = ["KIND", "HEADER", "LtiMatrices", "init", "lti_design", "lti_matrices", "step"]


class LtiMatrices(TypedDict):
    """The matrices of :func:`lti_design` by name, to pass as ``**m``.

    Shapes (n, n), (n, 3), (n,), (n,), (3,) for ``A``, ``B``, ``E``, ``C``, ``D``.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray


def lti_design(
    controller_id: str,
    spec: DesignSpec,
    *,
    A: np.ndarray,
    B: np.ndarray,
    E: np.ndarray,
    C: np.ndarray,
    D: np.ndarray,
    v_max: float,
    u0: float = 0.0,
    aw: int = -1,
    state_names: tuple[str, ...] = (),
    record: DesignRecord,
) -> ControllerDesign:
    """Pack discrete controller matrices into a :class:`ControllerDesign` of the LTI kernel.

    Parameters
    ----------
    A, B, E, C, D : array_like
        Shapes (n, n), (n, 3), (n,), (n,), (3,); inputs ordered ``[ref, angle, current]``.
    v_max : float
        Output limit [V].
    u0 : float
        Constant output offset [V].
    aw : int
        Index of the integrator state protected by anti-windup (-1: none).
    record : DesignRecord
        What the design achieved (poles, settling time, ...).
    """
    A = np.atleast_2d(np.asarray(A, float))
    n = 0 if A.size == 0 else A.shape[0]
    A = A.reshape(n, n)
    B = np.asarray(B, float).reshape(n, N_INPUTS)
    E = np.asarray(E, float).reshape(n)
    C = np.asarray(C, float).reshape(n)
    D = np.asarray(D, float).reshape(N_INPUTS)
    if not -1 <= aw < max(n, 1) or (aw >= 0 and n == 0):
        raise DesignError(f"aw: state index {aw} out of range for {n} states")
    blk = block_offsets(n)
    params = np.zeros(blk.end)
    params[P_N], params[P_VMAX], params[P_U0], params[P_AW] = n, v_max, u0, aw
    params[P_DITHER_AMPLITUDE] = spec.dither_amplitude_V
    params[P_DITHER_FREQUENCY] = spec.dither_frequency_Hz
    params[P_H] = spec.sample_time_s
    params[blk.A : blk.B] = A.ravel()
    params[blk.B : blk.E] = B.ravel()
    params[blk.E : blk.C] = E
    params[blk.C : blk.D] = C
    params[blk.D : blk.end] = D
    names = list(HEADER)
    names += [f"A[{i},{j}]" for i in range(n) for j in range(n)]
    names += [f"B[{i},{m}]" for i in range(n) for m in INPUT_NAMES]
    names += [f"E[{i}]" for i in range(n)] + [f"C[{i}]" for i in range(n)]
    names += [f"D[{m}]" for m in INPUT_NAMES]
    return ControllerDesign(
        id=controller_id,
        kind=KIND,
        params=params,
        param_names=tuple(names),
        state_names=tuple(state_names or (f"x{i}" for i in range(n)))
        + tuple(f"scratch{i}" for i in range(n)),
        spec=spec,
        record=record,
    )


def lti_matrices(design: ControllerDesign) -> dict[str, Any]:
    """Unpack the matrices of an LTI-kernel design: A, B, E, C, D, u0, aw, v_max, h."""
    p = design.params
    n = int(p[P_N])
    blk = block_offsets(n)
    return {
        "A": p[blk.A : blk.B].reshape(n, n),
        "B": p[blk.B : blk.E].reshape(n, N_INPUTS),
        "E": p[blk.E : blk.C].copy(),
        "C": p[blk.C : blk.D].copy(),
        "D": p[blk.D : blk.end].copy(),
        "u0": float(p[P_U0]),
        "aw": int(p[P_AW]),
        "v_max": float(p[P_VMAX]),
        "h": float(p[P_H]),
    }
