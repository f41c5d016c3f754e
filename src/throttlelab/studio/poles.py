"""The pole views' numbers: closed-loop poles and zeros, observer poles, root locus, Nyquist marks.

Every linear controller runs on the discrete LTI kernel (:mod:`throttlelab.controllers.lti`,
``u = C x + D m``, ``x+ = A x + B m + E v``, ``m = [ref, angle, current]``). Unsaturated
(``v = u``) and around the zero-order-hold model of the 3rd-order linear throttle
(:func:`~throttlelab.controllers.common.zoh_model`, states ``[i, w, th]``), the closed loop
from the demand to the angle is the discrete system (sample time ``h``)::

    xp+ = (Ad + Bv Dy Cy) xp + Bv C xc + Bv Dr r
    xc+ = (B_y + E Dy) Cy xp + (A + E C) xc + (B_r + E Dr) r
    th  = [0 0 1] xp

with ``Cy`` mapping ``xp`` onto ``[angle, current]``. Its poles are the eigenvalues of the
state matrix (z-plane), shown in the s-plane as ``log(z) / h`` [rad/s]; its zeros are the
finite invariant zeros (generalised eigenvalues of the Rosenbrock matrix). For the
observer families the observer's poles are the eigenvalues of the controller's own state
matrix ``A`` (the observer driven by the applied voltage, integrators at ``z = 1`` left
out) that are closed-loop poles (separation principle).

The settling-time specification is drawn as its boundary: a pole pair ``exp(-sigma t)``
enters the 5 % band (:data:`SETTLING_BAND`) at ``t = -ln(0.05) / sigma``, so a settling time
``Ts`` asks for ``Re s <= -sigma = ln(0.05) / Ts`` (s-plane) or ``|z| <= exp(-sigma h)``.

Root locus (the PID family, partial placement): the loop broken at the plant input,
``L(z)`` of :func:`~throttlelab.robustness.frequency.loop_transfer`, scaled by a gain ``k``;
the closed loop's poles are the eigenvalues of ``A_L - k B_L C_L`` (``k = 1``: the design).

Sliding-mode controllers have no linear closed loop: :func:`pole_zero_map` returns a map
with ``applicable`` False and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "SETTLING_BAND",
    "PoleZeroMap",
    "RootLocus",
    "closed_loop_matrices",
    "is_pid_family",
    "nyquist_marks",
    "pole_views_of",
    "pole_zero_map",
    "root_locus",
    "settling_sigma",
    "to_s_plane",
]

#: the thesis's settling band: within +/- 5 % of the step from the settling time on
SETTLING_BAND = 0.05
#: the gains of the root locus, relative to the design's loop gain (1: the design)
LOCUS_GAINS = tuple(float(g) for g in np.unique(np.concatenate([np.logspace(-2, 2, 161), [1.0]])))

_CY = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # [angle, current] of [i, w, th]


def settling_sigma(settling_time_s: float, *, band: float = SETTLING_BAND) -> float:
    """The decay rate ``sigma`` [1/s] whose envelope ``exp(-sigma t)`` reaches ``band`` at
    ``settling_time_s`` [s]: ``-ln(band) / Ts`` (about 3.0 / Ts for the 5 % band)."""
    if not (settling_time_s > 0 and math.isfinite(settling_time_s)):
        raise ValueError(
            f"settling_time_s: must be a positive number of seconds, got {settling_time_s!r}"
        )
    return -math.log(band) / settling_time_s


def to_s_plane(z: np.ndarray, h: float) -> np.ndarray:
    """z-plane points as s-plane locations ``log(z) / h`` [rad/s] (``z = 0``: -inf)."""
    z = np.asarray(z, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(z) / h


def closed_loop_matrices(design, params) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D, h)`` of the discrete closed loop from the demand to the angle (module
    docstring); ``ValueError`` for a design that is not on the LTI kernel."""
    from ..controllers.common import zoh_model
    from ..controllers.lti import KIND, lti_matrices

    if design.kind != KIND:
        raise ValueError(
            f"design: {design.id!r} is not a linear (LTI-kernel) controller; "
            "it has no linear closed loop"
        )
    m = lti_matrices(design)
    h = m["h"]
    ad, bv, _ = zoh_model(params, h)
    bv = bv.reshape(-1, 1)
    a, b, e = m["A"], m["B"], m["E"].reshape(-1, 1)
    c, d = m["C"].reshape(1, -1), m["D"].reshape(1, 3)
    dr, dy = d[:, :1], d[:, 1:]
    br, by = b[:, :1], b[:, 1:]
    top = np.hstack([ad + bv @ dy @ _CY, bv @ c])
    bottom = np.hstack([(by + e @ dy) @ _CY, a + e @ c])
    big_a = np.vstack([top, bottom])  # no controller state (P): bottom has no rows
    big_b = np.vstack([bv @ dr, br + e @ dr])
    big_c = np.zeros((1, big_a.shape[0]))
    big_c[0, 2] = 1.0
    return big_a, big_b, big_c, np.zeros((1, 1)), h


def _invariant_zeros(a, b, c, d) -> np.ndarray:
    """Finite invariant zeros of a SISO ``(A, B, C, D)``: the finite generalised eigenvalues
    of the Rosenbrock pencil ``[[A, B], [C, D]] - z [[I, 0], [0, 0]]``."""
    from scipy import linalg

    n = a.shape[0]
    m = np.block([[a, b], [c, d]])
    nn = np.zeros_like(m)
    nn[:n, :n] = np.eye(n)
    w = linalg.eigvals(m, nn)
    return w[np.isfinite(w) & (np.abs(w) < 1e12)]


def _matched(pool: np.ndarray, wanted: np.ndarray, tol: float) -> np.ndarray:
    """A mask over ``pool``: one entry per element of ``wanted`` that lies within ``tol``
    (nearest first, each pool entry used once)."""
    mask = np.zeros(pool.size, dtype=bool)
    for w in wanted:
        free = np.flatnonzero(~mask)
        if not free.size:
            break
        k = free[np.argmin(np.abs(pool[free] - w))]
        if abs(pool[k] - w) <= tol:
            mask[k] = True
    return mask


@dataclass(frozen=True)
class PoleZeroMap:
    """The closed loop's poles and zeros of one design, on the z-plane.

    Attributes
    ----------
    applicable : bool
        False for a design without a linear closed loop (``reason`` says why).
    poles_z, zeros_z : ndarray of complex
        Closed-loop poles and finite zeros from the demand to the angle (z-plane).
    observer : ndarray of bool
        Per pole, whether it is one of the observer's (observer families only).
    sample_time_s : float
        ``h`` [s]; the s-plane locations are ``log(z) / h`` [rad/s].
    sigma : float
        The settling-time boundary ``-ln(0.05) / Ts`` [1/s] of the design's specification.
    reason : str
    """

    applicable: bool
    poles_z: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    zeros_z: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    observer: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    sample_time_s: float = math.nan
    sigma: float = math.nan
    reason: str = ""

    @property
    def poles_s(self) -> np.ndarray:
        """The poles as s-plane locations [rad/s]."""
        return to_s_plane(self.poles_z, self.sample_time_s)

    @property
    def zeros_s(self) -> np.ndarray:
        """The finite zeros as s-plane locations [rad/s] (a zero at ``z = 0`` has none)."""
        s = to_s_plane(self.zeros_z, self.sample_time_s)
        return s[np.isfinite(s)]

    @property
    def boundary_radius(self) -> float:
        """The z-plane settling boundary ``exp(-sigma h)``."""
        return math.exp(-self.sigma * self.sample_time_s)


def observer_poles(design) -> np.ndarray:
    """The observer's poles (z-plane) of an observer design: eigenvalues of the controller's
    state matrix ``A`` other than its integrators (``z = 1``); empty for the others."""
    from ..controllers.lti import lti_matrices

    if "observer_settling_time_s" not in design.record.as_dict():
        return np.zeros(0, complex)
    a = lti_matrices(design)["A"]
    w = np.linalg.eigvals(a) if a.size else np.zeros(0, complex)
    return w[np.abs(w - 1.0) > 1e-9]


def pole_zero_map(design, params) -> PoleZeroMap:
    """The :class:`PoleZeroMap` of ``design`` closed around ``params``' linear model."""
    ts = float(design.spec.settling_time_s)
    sigma = settling_sigma(ts)
    try:
        a, b, c, d, h = closed_loop_matrices(design, params)
    except ValueError as exc:
        return PoleZeroMap(
            False, sample_time_s=design.spec.sample_time_s, sigma=sigma, reason=str(exc)
        )
    poles = np.linalg.eigvals(a)
    poles = poles[np.lexsort((poles.imag, -np.abs(poles)))]
    zeros = _invariant_zeros(a, b, c, d)
    obs = _matched(poles, observer_poles(design), 2e-3)  # repeated poles split ~1e-4
    return PoleZeroMap(True, poles, zeros, obs, float(h), sigma)


@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles (z-plane) as the loop gain is scaled by ``gains``.

    Attributes
    ----------
    gains : ndarray, shape (G,)
        Factors on the design's loop gain (1: the design).
    poles_z : ndarray of complex, shape (G, n)
        The poles at each gain (unordered within a row).
    sample_time_s : float
    """

    gains: np.ndarray
    poles_z: np.ndarray
    sample_time_s: float

    @property
    def design_poles_z(self) -> np.ndarray:
        """The poles at the design's own gain (``k = 1``)."""
        return self.poles_z[int(np.argmin(np.abs(self.gains - 1.0)))]


def root_locus(design, params, *, gains=LOCUS_GAINS) -> RootLocus:
    """The :class:`RootLocus` of ``design``'s loop ``L(z)`` (broken at the plant input)."""
    from ..robustness.frequency import loop_transfer

    sys = loop_transfer(design, params)
    a, b, c = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    g = np.asarray(gains, dtype=float)
    rows = np.linalg.eigvals(a[None, :, :] - g[:, None, None] * (b @ c)[None, :, :])
    return RootLocus(g, rows, float(sys.dt))


def nyquist_marks(margins: dict) -> dict[str, list[Any]]:
    """The points of the Nyquist plot where the margins are read (from ``margins``, the
    ``as_dict`` of the loop's margins): the crossings of the negative real axis at
    ``-1 / GM`` (``gain_margin_dB``, ``gain_margin_low_dB``) and of the unit circle at
    angle ``PM - 180 deg`` (``phase_margin_deg``). Columns ``x``, ``y``, ``kind``,
    ``value`` (dB or deg), ``w`` (the crossing's frequency [rad/s]) and ``label``."""
    out: dict[str, list] = {"x": [], "y": [], "kind": [], "value": [], "w": [], "label": []}
    for key in ("gain_margin_dB", "gain_margin_low_dB"):
        gm = margins.get(key)
        if gm is not None and math.isfinite(gm):
            out["x"].append(-(10.0 ** (-gm / 20.0)))
            out["y"].append(0.0)
            out["kind"].append("gain margin" if "low" not in key else "lower gain margin")
            out["value"].append(float(gm))
            out["w"].append(margins.get(key.replace("_dB", "_frequency_rad_s")))
            out["label"].append(f"GM {gm:.3g} dB")
    pm = margins.get("phase_margin_deg")
    if pm is not None and math.isfinite(pm):
        ang = math.radians(pm - 180.0)
        out["x"].append(math.cos(ang))
        out["y"].append(math.sin(ang))
        out["kind"].append("phase margin")
        out["value"].append(float(pm))
        out["w"].append(margins.get("phase_margin_frequency_rad_s"))
        out["label"].append(f"PM {pm:.3g} deg")
    return out


def is_pid_family(controller_id: str) -> bool:
    """Whether ``controller_id`` is of the PID family (the catalog's partial placement:
    p, p-dither, pi, ipd, dpi, dpi-ff, pid): the ones with a root locus view."""
    from ..controllers.catalog import CATALOG

    entry = CATALOG.get(controller_id)
    return entry is not None and entry.placement == "partial"


def pole_views_of(design, params) -> tuple[PoleZeroMap, RootLocus | None]:
    """The pole-zero map of ``design`` and, for the PID family, its root locus (a map
    that cannot be computed comes back not applicable, saying why: the step stands)."""
    try:
        pz = pole_zero_map(design, params)
        locus = root_locus(design, params) if pz.applicable and is_pid_family(design.id) else None
    except (ValueError, np.linalg.LinAlgError) as exc:
        return PoleZeroMap(False, reason=f"the poles could not be computed: {exc}"), None
    return pz, locus
