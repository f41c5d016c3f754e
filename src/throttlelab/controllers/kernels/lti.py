"""Compiled kernel of the discrete linear controller (kind 2), shared by every linear design.

One discrete state-space system with three measured inputs ``m = [ref, angle, current]``
and the applied voltage fed back to its own state (observers and anti-windup need it)::

    u[k]   = u0 + C x[k] + D m[k] + dither(t_k)
    v[k]   = sat(u[k])                       (+/- v_max)
    x[k+1] = A x[k] + B m[k] + E v[k]

``u0`` is a constant feed-forward. Anti-windup by conditional integration: if state ``aw``
is an integrator and the output is saturated, its update is skipped whenever it would push
``u`` further into the limit. Dither ``a sin(2 pi f t)`` is added before the limit. The
state vector holds the n states followed by n scratch slots (the update needs the old
state while it writes the new one, and the kernel must not allocate).

Parameter vector: the header (indices ``P_N`` ... ``P_H``), then the blocks ``A`` (n*n,
row-major), ``B`` (n * ``N_INPUTS``, row-major), ``E`` (n), ``C`` (n), ``D`` (``N_INPUTS``);
:func:`block_offsets` gives where each block starts. The design side
(:mod:`throttlelab.controllers.lti`) packs and unpacks with the same constants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

from ... import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)

__all__ = [
    "HEADER",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "IN_ANGLE",
    "IN_CURRENT",
    "IN_REF",
    "KIND",
    "N_HEADER",
    "N_INPUTS",
    "PARAM_NOTES",
    "P_A",
    "P_AW",
    "P_DITHER_AMPLITUDE",
    "P_DITHER_FREQUENCY",
    "P_H",
    "P_N",
    "P_U0",
    "P_VMAX",
    "REF_DOC",
    "Blocks",
    "block_offsets",
    "init",
    "needs_current",
    "param_unit_ratios",
    "step",
]

#: Dispatch code of this kernel (``ControllerDesign.kind``).
KIND = 2

# Header of the parameter vector.
P_N = 0  #: number of states n
P_VMAX = 1  #: output limit [V]
P_U0 = 2  #: constant output offset [V]
P_AW = 3  #: index of the integrator protected by anti-windup (-1: none)
P_DITHER_AMPLITUDE = 4  #: dither amplitude [V]
P_DITHER_FREQUENCY = 5  #: dither frequency [Hz]
P_H = 6  #: sample time [s]
HEADER = (
    "n",
    "v_max [V]",
    "u0 [V]",
    "aw",
    "dither amplitude [V]",
    "dither frequency [Hz]",
    "h [s]",
)
N_HEADER = len(HEADER)
#: Start of the ``A`` block (the first after the header).
P_A = N_HEADER

# Measured inputs m = [ref, angle, current]: columns of B, entries of D.
IN_REF = 0
IN_ANGLE = 1
IN_CURRENT = 2
INPUT_NAMES = ("ref", "angle", "current")
INPUT_UNITS = ("rad", "rad", "A")
N_INPUTS = len(INPUT_NAMES)

#: What the demand input means (for the generated C's usage note).
REF_DOC = "position demand [rad]"
#: Extra notes on parameters for the generated C (index -> text).
PARAM_NOTES = {P_N: "number of controller states", P_AW: "anti-windup state index (-1: none)"}


class Blocks(NamedTuple):
    """Start index of each matrix block in the parameter vector, and the vector's length."""

    A: int
    B: int
    E: int
    C: int
    D: int
    end: int


def block_offsets(n: int) -> Blocks:
    """Where the blocks of an ``n``-state design start (the arithmetic of :func:`step`)."""
    a0 = P_A
    b0 = a0 + n * n
    e0 = b0 + N_INPUTS * n
    c0 = e0 + n
    d0 = c0 + n
    return Blocks(a0, b0, e0, c0, d0, d0 + N_INPUTS)


@njit(cache=True, inline="always")
def init(p, x, ref, angle, current):
    for j in range(x.shape[0]):
        x[j] = 0.0


@njit(cache=True, inline="always")
def step(p, x, ref, angle, current, t):
    n = int(p[P_N])
    vmax = p[P_VMAX]
    aw = int(p[P_AW])
    # block starts, as in block_offsets()
    a0 = P_A
    b0 = a0 + n * n
    e0 = b0 + N_INPUTS * n
    c0 = e0 + n
    d0 = c0 + n
    u = p[P_U0] + p[d0 + IN_REF] * ref + p[d0 + IN_ANGLE] * angle + p[d0 + IN_CURRENT] * current
    for j in range(n):
        u += p[c0 + j] * x[j]
    if p[P_DITHER_AMPLITUDE] != 0.0:
        u += p[P_DITHER_AMPLITUDE] * math.sin(2.0 * math.pi * p[P_DITHER_FREQUENCY] * t)
    v = min(max(u, -vmax), vmax)
    hold = aw if (aw >= 0 and v != u) else -1
    # x[k+1] = A x + B m + E v; the new state goes to the scratch half x[n:2n] first
    for j in range(n):
        bj = b0 + N_INPUTS * j
        s = p[bj + IN_REF] * ref + p[bj + IN_ANGLE] * angle + p[bj + IN_CURRENT] * current
        s += p[e0 + j] * v
        for k in range(n):
            s += p[a0 + n * j + k] * x[k]
        if j == hold and p[c0 + j] * (s - x[j]) * (u - v) > 0.0:
            s = x[j]  # conditional integration: do not wind further into the limit
        x[n + j] = s
    for j in range(n):
        x[j] = x[n + j]
    return v


def needs_current(p: np.ndarray) -> bool:
    """Whether the output depends on the measured current (a non-zero B or D entry)."""
    n = int(p[P_N])
    blk = block_offsets(n)
    b = p[blk.B : blk.E].reshape(n, N_INPUTS)
    return bool(np.any(b[:, IN_CURRENT] != 0.0) or p[blk.D + IN_CURRENT] != 0.0)


def param_unit_ratios(p: np.ndarray, state_units: Sequence[str]) -> dict[int, tuple[str, str]]:
    """Unit of each matrix entry as ``(numerator, denominator)``, by parameter index.

    ``state_units`` are the units of the states (at least ``n`` of them); the output is V
    and the inputs are in :data:`INPUT_UNITS`.
    """
    n = int(p[P_N])
    blk = block_offsets(n)
    su = list(state_units[:n])
    out: dict[int, tuple[str, str]] = {}
    for i in range(n):
        for j in range(n):
            out[blk.A + n * i + j] = (su[i], su[j])
        for m in range(N_INPUTS):
            out[blk.B + N_INPUTS * i + m] = (su[i], INPUT_UNITS[m])
        out[blk.E + i] = (su[i], "V")
        out[blk.C + i] = ("V", su[i])
    for m in range(N_INPUTS):
        out[blk.D + m] = ("V", INPUT_UNITS[m])
    return out
