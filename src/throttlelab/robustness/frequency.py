"""Frequency-domain robustness of the linear loops: margins and disturbance sensitivity.

Every linear controller runs on the discrete LTI kernel (:mod:`throttlelab.controllers.lti`)::

    u = u0 + C x + D m,    x+ = A x + B m + E v,    m = [ref, angle, current]

Unsaturated, the applied voltage is ``v = u``, so the controller is the discrete system with
matrices ``A + E C`` and ``B + E D`` from the measurements to ``u`` (the constant ``u0`` and the
dither are left out of the linear analysis). The plant is the zero-order-hold model of the
3rd-order linear throttle (states ``[i, w, th]``, :func:`~throttlelab.controllers.common.
zoh_model`) at the controller sample time ``h``, measured as ``[angle, current] = [th, i]``.

The loop is broken at the plant input (the voltage). With the controller's measurement part
``K(z)`` (1 x 2, from ``[angle, current]`` to ``u``, the demand set to zero) and the plant
``P(z)`` (2 x 1, from ``v`` to ``[angle, current]``) the loop transfer, in the
negative-feedback convention of python-control, is ``L(z) = -K(z) P(z)``; the closed loop is
stable when ``1 + L`` has no zeros outside the unit circle. Gain and phase margins, the
crossover frequencies and the modulus (stability) margin ``min |1 + L|`` are the verified
margins of :mod:`~throttlelab.robustness.margins` (each confirmed by the closed loop's
eigenvalues; :func:`control.stability_margins` gave ``lsf-i``, whose phase crosses -180 deg
at ``pi / h``, an infinite gain margin); the sensitivity is ``S = 1 / (1 + L)``.

Disturbance sensitivity: the closed-loop transfer from a torque ``Td`` at the plate (the
second input of :func:`~throttlelab.linear.linear_model` with ``disturbance=True``, held over
the sample like the scenarios' torque) to the angle, in rad per N m. Its DC value is
``1 / (ks + Kt Kp / Ra)`` for a P loop and zero with integral action.

Sliding-mode controllers (kernel kind 3) have no loop transfer function: here they come back
marked not applicable. Their margins and disturbance sensitivity are found by simulation
instead, in :mod:`~throttlelab.robustness.smc_margins` (gain and delay inserted between
controller and plant, bisection on the settling of the simulated loop);
:func:`~throttlelab.robustness.margins.margins_of` gives either kind. Frequencies are in
rad/s (``z = exp(j omega h)``), up to ``pi / h``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, optimize

from .._validate import count
from ..controllers.base import ControllerDesign
from ..controllers.common import zoh_model
from ..controllers.lti import KIND
from ..linear import linear_model
from ..params import ThrottleParams
from .margins import LoopMargins, controller_matrices, design_margins

__all__ = [
    "FrequencyAssessment",
    "assess_frequency",
    "closed_loop_disturbance",
    "loop_transfer",
]

# measurement map from the plant state [i, w, th] to the measured [angle, current]
_CY = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
_C_ANGLE = np.array([[0.0, 0.0, 1.0]])


def _require_lti(design: ControllerDesign) -> None:
    if not isinstance(design, ControllerDesign):
        raise ValueError(f"design: expected a ControllerDesign, got {type(design).__name__}")
    if design.kind != KIND:
        raise ValueError(
            f"design: {design.id!r} (kernel kind {design.kind}) is not a linear LTI-kernel "
            "controller; no loop transfer function exists"
        )


def _zoh_disturbance(params: ThrottleParams, h: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH model of the plant with both inputs: ``Ad`` and ``[Bv, Bd]`` (voltage, torque)."""
    model = linear_model(params, disturbance=True)
    n = model.order
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = model.A * h
    big[:n, n:] = model.B * h
    e = linalg.expm(big)
    return e[:n, :n], e[:n, n:]


def _loop_matrices(design: ControllerDesign, params: ThrottleParams):
    h = design.spec.sample_time_s
    ad, bv, _ = zoh_model(params, h)
    ak, bk, ck, dk = controller_matrices(design)
    n, nc = ad.shape[0], ak.shape[0]
    # states [xp; xc]: xp+ = Ad xp + Bv v,  xc+ = Ak xc + Bk Cy xp,  L = -(Ck xc + Dk Cy xp)
    a = np.block([[ad, np.zeros((n, nc))], [bk @ _CY, ak]])
    b = np.vstack([bv.reshape(n, 1), np.zeros((nc, 1))])
    c = -np.hstack([dk @ _CY, ck])
    return a, b, c, np.zeros((1, 1)), h


def loop_transfer(design: ControllerDesign, params: ThrottleParams):
    """The loop transfer ``L(z)`` broken at the plant input, as a discrete ``control.StateSpace``.

    Parameters
    ----------
    design : ControllerDesign
        An LTI-kernel design (``design.kind == controllers.lti.KIND``).
    params : ThrottleParams
        The plant the loop is closed around (its linear model).

    Returns
    -------
    control.StateSpace
        SISO, ``dt = h`` (the controller sample time), states ``[i, w, th, controller...]``;
        negative-feedback convention: the closed loop is ``1 / (1 + L)``. ``ValueError``
        if ``design`` is not an LTI-kernel controller.
    """
    import control

    _require_lti(design)
    a, b, c, d, h = _loop_matrices(design, params)
    return control.ss(a, b, c, d, h)


def closed_loop_disturbance(design: ControllerDesign, params: ThrottleParams):
    """Closed-loop transfer from a plate torque ``Td`` [N m] to the angle [rad] (discrete).

    The demand is held at zero; the torque enters the ZOH plant through its second input
    ``[0, 1/Jx, 0]`` of the continuous model. Returns a ``control.StateSpace`` with
    ``dt = h``.
    """
    import control

    _require_lti(design)
    h = design.spec.sample_time_s
    ad, bvd = _zoh_disturbance(params, h)
    bv, bd = bvd[:, :1], bvd[:, 1:]
    ak, bk, ck, dk = controller_matrices(design)
    nc = ak.shape[0]
    # v = Ck xc + Dk Cy xp (unsaturated)
    a = np.block([[ad + bv @ dk @ _CY, bv @ ck], [bk @ _CY, ak]])
    b = np.vstack([bd, np.zeros((nc, 1))])
    c = np.hstack([_C_ANGLE, np.zeros((1, nc))])
    return control.ss(a, b, c, np.zeros((1, 1)), h)


def _response(sys, w: np.ndarray) -> np.ndarray:
    """Complex frequency response of a discrete SISO ``StateSpace`` at ``omega`` [rad/s]."""
    z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * sys.dt)
    n = sys.A.shape[0]
    if n == 0:
        return np.full(z.shape, complex(sys.D[0, 0]))
    x = np.linalg.solve(
        z[:, None, None] * np.eye(n) - sys.A, np.broadcast_to(sys.B, (z.size, n, 1))
    )
    return (sys.C @ x)[:, 0, 0] + sys.D[0, 0]


@dataclass(frozen=True)
class FrequencyAssessment:
    """Margins and disturbance sensitivity of one linear loop (see the module docstring).

    Attributes
    ----------
    applicable : bool
        False for controllers without a loop transfer function (sliding mode, open loop);
        every number is then nan and every array empty.
    reason : str
        Why not applicable (empty when applicable).
    gain_margin : float
        Upper gain margin (factor on the voltage at which a closed-loop eigenvalue reaches
        the unit circle; inf when none up to 1e6, see :mod:`.margins`).
    gain_margin_dB : float
        The same in dB, ``20 log10(gain_margin)``.
    phase_margin_deg : float
        Phase margin [deg] (inf when ``|L|`` never crosses 1).
    gain_crossover_rad_s, phase_crossover_rad_s : float
        Frequencies of the phase-margin and gain-margin crossings [rad/s] (nan if none).
    stability_margin : float
        Modulus margin ``min |1 + L| = 1 / max |S|`` (dimensionless).
    disturbance_peak_rad_per_Nm : float
        Peak over frequency of ``|th / Td|`` [rad/(N m)] (the DC value when largest there).
    disturbance_peak_dB : float
        The same in dB re 1 rad/(N m).
    disturbance_peak_frequency_rad_s : float
        Frequency of the peak [rad/s] (0 when the peak is the DC value).
    disturbance_dc_rad_per_Nm : float
        Static ``th / Td`` [rad/(N m)] (0 with integral action).
    frequencies_rad_s : ndarray, shape (F,)
        Log-spaced evaluation grid [rad/s], up to just below ``pi / h``.
    disturbance_magnitude : ndarray, shape (F,)
        ``|th / Td|`` [rad/(N m)] on the grid.
    loop_magnitude : ndarray, shape (F,)
        ``|L|`` on the grid.
    loop_phase_deg : ndarray, shape (F,)
        Unwrapped phase of ``L`` [deg].
    sensitivity_peak : float
        ``max |S|`` on the grid (and refined); ``1 / stability_margin``.
    sensitivity_magnitude : ndarray, shape (F,)
        ``|S| = 1 / |1 + L|`` on the grid.
    closed_loop_stable : bool
        All closed-loop poles inside the unit circle (margins of an unstable loop are not
        margins; check this first).
    controller : str
        The controller.
    sample_time_s : float
        Sample time ``h`` of the discrete loop [s].
    margins : LoopMargins or None
        All the verified margins (lower gain margin, delay margins, ...); None when not
        applicable.
    """

    applicable: bool
    reason: str
    gain_margin: float
    gain_margin_dB: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    stability_margin: float
    disturbance_peak_rad_per_Nm: float
    disturbance_peak_frequency_rad_s: float
    disturbance_dc_rad_per_Nm: float
    frequencies_rad_s: np.ndarray = field(repr=False)
    disturbance_magnitude: np.ndarray = field(repr=False)
    loop_magnitude: np.ndarray = field(repr=False)
    loop_phase_deg: np.ndarray = field(repr=False)
    disturbance_peak_dB: float = math.nan
    sensitivity_peak: float = math.nan
    sensitivity_magnitude: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    closed_loop_stable: bool = False
    controller: str = ""
    sample_time_s: float = math.nan
    margins: LoopMargins | None = field(default=None, repr=False)

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    _SCALARS = (
        "gain_margin",
        "gain_margin_dB",
        "phase_margin_deg",
        "gain_crossover_rad_s",
        "phase_crossover_rad_s",
        "stability_margin",
        "sensitivity_peak",
        "disturbance_peak_rad_per_Nm",
        "disturbance_peak_dB",
        "disturbance_peak_frequency_rad_s",
        "disturbance_dc_rad_per_Nm",
        "sample_time_s",
    )
    _ARRAYS = (
        "frequencies_rad_s",
        "disturbance_magnitude",
        "loop_magnitude",
        "loop_phase_deg",
        "sensitivity_magnitude",
    )

    def as_dict(self, *, arrays: bool = False) -> dict[str, object]:
        """JSON-ready summary (inf and nan as ``None``); ``arrays``: add the response arrays."""

        def clean(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        out: dict[str, object] = {
            "controller": self.controller,
            "applicable": self.applicable,
            "reason": self.reason,
            "closed_loop_stable": self.closed_loop_stable,
            "gain_margin_infinite": self.applicable and math.isinf(self.gain_margin),
            "phase_margin_infinite": self.applicable and math.isinf(self.phase_margin_deg),
        }
        out.update({k: clean(getattr(self, k)) for k in self._SCALARS})
        if self.margins is not None:
            out["margins"] = self.margins.as_dict()
        if arrays:
            out.update({k: [clean(v) for v in getattr(self, k)] for k in self._ARRAYS})
        return out


def _not_applicable(design: ControllerDesign, reason: str) -> FrequencyAssessment:
    nan, empty = math.nan, np.zeros(0)
    return FrequencyAssessment(
        False,
        reason,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        nan,
        empty,
        empty,
        empty,
        empty,
        controller=design.id,
        sample_time_s=float(design.spec.sample_time_s),
    )


def _refined_peak(mag_of, w: np.ndarray, mag: np.ndarray) -> tuple[float, float]:
    """Peak of ``mag_of(omega)`` near the grid maximum ``mag``, refined in log omega."""
    k = int(np.argmax(mag))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    if hi <= lo:
        return float(mag[k]), float(w[k])
    res = optimize.minimize_scalar(
        lambda lw: -mag_of(math.exp(lw)),
        bounds=(math.log(lo), math.log(hi)),
        method="bounded",
        options={"xatol": 1e-6},
    )
    if -res.fun > mag[k]:
        return float(-res.fun), float(math.exp(res.x))
    return float(mag[k]), float(w[k])


def assess_frequency(
    design: ControllerDesign, params: ThrottleParams, *, n_points: int = 400
) -> FrequencyAssessment:
    """Margins, sensitivity and torque-disturbance sensitivity of a designed linear loop.

    Parameters
    ----------
    design : ControllerDesign
        The controller; LTI-kernel designs are analysed, others (sliding mode, open loop)
        come back marked not applicable with the reason.
    params : ThrottleParams
        The plant (its 3rd-order linear model, ZOH at the controller sample time).
    n_points : int, keyword-only
        Points of the log-spaced frequency grid from 0.01 rad/s to just below ``pi / h``.

    Returns
    -------
    FrequencyAssessment
    """
    count(n_points, "n_points", minimum=10)
    if not isinstance(params, ThrottleParams):
        raise ValueError(f"params: expected ThrottleParams, got {type(params).__name__}")
    if not isinstance(design, ControllerDesign):
        _require_lti(design)  # raises, naming the argument
    if design.kind != KIND:
        what = "sliding-mode" if design.kind == 3 else "non-linear or open-loop"
        return _not_applicable(
            design,
            f"{design.id!r} is a {what} controller (kernel kind {design.kind}, not the linear "
            f"LTI kernel {KIND}): it has no loop transfer function, so margins and the "
            "frequency response are not defined; use the time-domain fault and Monte Carlo tests",
        )
    h = design.spec.sample_time_s
    loop = loop_transfer(design, params)
    dist = closed_loop_disturbance(design, params)
    stable = bool(np.all(np.abs(np.linalg.eigvals(dist.A)) < 1.0))
    w = np.logspace(-2.0, math.log10(0.999 * math.pi / h), n_points)
    lw = _response(loop, w)
    lm = design_margins(design, params)
    gm, pm, sm = lm.gain_margin, lm.phase_margin_deg, lm.modulus_margin
    wpc, wgc = lm.gain_margin_frequency_rad_s, lm.phase_margin_frequency_rad_s
    dw = np.abs(_response(dist, w))
    s_mag = 1.0 / np.abs(1.0 + lw)
    eye = np.eye(dist.A.shape[0])
    dc = float((dist.C @ np.linalg.solve(eye - dist.A, dist.B))[0, 0])
    peak, w_peak = _refined_peak(lambda x: abs(_response(dist, x)[0]), w, dw)
    if abs(dc) >= peak:
        peak, w_peak = abs(dc), 0.0
    s_peak, _ = _refined_peak(lambda x: 1.0 / abs(1.0 + _response(loop, x)[0]), w, s_mag)
    return FrequencyAssessment(
        applicable=True,
        reason="",
        gain_margin=gm,
        gain_margin_dB=20.0 * math.log10(gm) if gm > 0 else math.nan,
        phase_margin_deg=pm,
        gain_crossover_rad_s=wgc,
        phase_crossover_rad_s=wpc,
        stability_margin=sm,
        disturbance_peak_rad_per_Nm=peak,
        disturbance_peak_frequency_rad_s=w_peak,
        disturbance_dc_rad_per_Nm=dc,
        frequencies_rad_s=w,
        disturbance_magnitude=dw,
        loop_magnitude=np.abs(lw),
        loop_phase_deg=np.degrees(np.unwrap(np.angle(lw))),
        disturbance_peak_dB=20.0 * math.log10(peak) if peak > 0 else -math.inf,
        sensitivity_peak=max(s_peak, float(s_mag.max())),
        sensitivity_magnitude=s_mag,
        closed_loop_stable=stable,
        controller=design.id,
        sample_time_s=float(h),
        margins=lm,
    )
