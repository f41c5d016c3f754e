"""The discrete linear controller kernel shared by every linear controller.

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

The parameter vector packs, in order: ``n, v_max, u0, aw, dither_amplitude,
dither_frequency, h``, then ``A`` (n*n, row-major), ``B`` (n*3), ``E`` (n), ``C`` (n),
``D`` (3). :func:`lti_design` builds a :class:`ControllerDesign` from the matrices and
:func:`lti_matrices` unpacks them again (for analysis and code generation).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from .base import ControllerDesign, DesignError, DesignSpec

__all__ = ["KIND", "HEADER", "init", "lti_design", "lti_matrices", "step"]

KIND = 2
HEADER = ("n", "v_max [V]", "u0 [V]", "aw", "dither amplitude [V]", "dither frequency [Hz]",
          "h [s]")  # fmt: skip
_OFF = len(HEADER)


@njit(cache=True)
def init(p, x, ref, angle, current):
    for j in range(x.shape[0]):
        x[j] = 0.0


@njit(cache=True)
def step(p, x, ref, angle, current, t):
    n = int(p[0])
    vmax = p[1]
    aw = int(p[3])
    a0 = _OFF
    b0 = a0 + n * n
    e0 = b0 + 3 * n
    c0 = e0 + n
    d0 = c0 + n
    u = p[2] + p[d0] * ref + p[d0 + 1] * angle + p[d0 + 2] * current
    for j in range(n):
        u += p[c0 + j] * x[j]
    if p[4] != 0.0:
        u += p[4] * math.sin(2.0 * math.pi * p[5] * t)
    v = min(max(u, -vmax), vmax)
    hold = aw if (aw >= 0 and v != u) else -1
    # x[k+1] = A x + B m + E v; the new state goes to the scratch half x[n:2n] first
    for j in range(n):
        s = p[b0 + 3 * j] * ref + p[b0 + 3 * j + 1] * angle + p[b0 + 3 * j + 2] * current
        s += p[e0 + j] * v
        for k in range(n):
            s += p[a0 + n * j + k] * x[k]
        if j == hold and p[c0 + j] * (s - x[j]) * (u - v) > 0.0:
            s = x[j]  # conditional integration: do not wind further into the limit
        x[n + j] = s
    for j in range(n):
        x[j] = x[n + j]
    return v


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
    info: dict[str, Any] | None = None,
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
    """
    A = np.atleast_2d(np.asarray(A, float))
    n = 0 if A.size == 0 else A.shape[0]
    A = A.reshape(n, n)
    B = np.asarray(B, float).reshape(n, 3)
    E = np.asarray(E, float).reshape(n)
    C = np.asarray(C, float).reshape(n)
    D = np.asarray(D, float).reshape(3)
    if not -1 <= aw < max(n, 1) or (aw >= 0 and n == 0):
        raise DesignError(f"aw: state index {aw} out of range for {n} states")
    header = [n, v_max, u0, aw, spec.dither_amplitude_V, spec.dither_frequency_Hz,
              spec.sample_time_s]  # fmt: skip
    params = np.concatenate([np.asarray(header, float), A.ravel(), B.ravel(), E, C, D])
    names = list(HEADER)
    names += [f"A[{i},{j}]" for i in range(n) for j in range(n)]
    names += [f"B[{i},{m}]" for i in range(n) for m in ("ref", "angle", "current")]
    names += [f"E[{i}]" for i in range(n)] + [f"C[{i}]" for i in range(n)]
    names += ["D[ref]", "D[angle]", "D[current]"]
    return ControllerDesign(
        id=controller_id,
        kind=KIND,
        params=params,
        param_names=tuple(names),
        state_names=tuple(state_names or (f"x{i}" for i in range(n)))
        + tuple(f"scratch{i}" for i in range(n)),
        spec=spec,
        info=info or {},
    )


def lti_matrices(design: ControllerDesign) -> dict[str, Any]:
    """Unpack the matrices of an LTI-kernel design: A, B, E, C, D, u0, aw, v_max, h."""
    p = design.params
    n = int(p[0])
    a0 = _OFF
    b0 = a0 + n * n
    e0 = b0 + 3 * n
    c0 = e0 + n
    d0 = c0 + n
    return {
        "A": p[a0:b0].reshape(n, n),
        "B": p[b0:e0].reshape(n, 3),
        "E": p[e0:c0].copy(),
        "C": p[c0:d0].copy(),
        "D": p[d0 : d0 + 3].copy(),
        "u0": float(p[2]),
        "aw": int(p[3]),
        "v_max": float(p[1]),
        "h": float(p[6]),
    }
