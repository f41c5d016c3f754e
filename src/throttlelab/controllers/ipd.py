"""IPD controller with partial pole placement and derivative filter (id ``ipd``).

This module also holds the design core shared by the PID-type ("traditional") controllers
``ipd``, ``dpi``, ``dpi-ff`` and ``pid`` (:mod:`.dpi`, :mod:`.pid`).

Structure
---------
The integral term acts on the control error, the proportional and the (filtered)
derivative terms on the measured angle only, so a demand step does not kick the output::

    u = Ki/s (r - y) - Kp y - Kd s / (1 + s Tf) y

Because the demand reaches the plant through the integrator only, the IPD needs no
precompensator: its closed loop has no zero from the controller except the fast one of
the derivative filter, at ``-1/Tf``.

Shared feedback design (all four ids)
-------------------------------------
IPD, DPI and PID differ only in which terms see the demand. Seen from the measured angle
they are the same controller ``F(s) = Ki/s + Kp + Kd s / (1 + s Tf)``, so they share the
same closed-loop poles and the same gains. The gains are designed by partial pole
placement:

* Model: the full 3rd-order model (states ``i, w, th``), discretised exactly (zero-order
  hold) at the controller sample time ``h``: ``th/v = Np(z) / Dp(z)``. The electrical pole
  (-951 rad/s) lies only 16 times left of the dominant poles at T_set = 0.1 s, so it is kept.
* Discrete controller: forward-Euler integrator ``h / (z - 1)`` (as in :mod:`.pi`) and a
  backward-Euler derivative filter ``s / (1 + s Tf) -> (z - 1) / ((h + Tf) z - Tf)``, whose
  pole ``a = Tf / (h + Tf)`` lies in (0, 1) for every ``Tf > 0`` (Tustin would ring for
  ``Tf < h/2``). Seen from the angle::

      F(z) = Ki h / (z - 1) + Kp + Kd (z - 1) / ((h + Tf) z - Tf)

* Closed-loop characteristic polynomial (degree 5, affine in the three gains)::

      A(z) = (z - 1)(z - a) Dp(z)
             + Np(z) [Ki h (z - a) + Kp (z - 1)(z - a) + Kd/(h + Tf) (z - 1)^2]

* Dominant poles: the structure has three gains, so three poles are placed: a triple pole
  at ``s = -p`` with Dodds' settling-time formula ``p = 1.5 (1 + 3) / T_set`` (the thesis's
  formula; 60 rad/s for T_set = 0.1 s), mapped exactly to ``z0 = exp(-p h)``. The three gains
  solve the linear equations ``A(z0) = A'(z0) = A''(z0) = 0``; the placement is therefore
  done on the discrete loop itself and the discretisation shifts no dominant pole.
* Remaining poles: ``A(z) / (z - z0)^3`` leaves a quadratic whose roots are where the
  structure puts the other two poles (about -1060 and -240 rad/s on the default throttle
  at T_set = 0.1 s); they are reported in ``record.extras["remaining_poles"]``. A specification for
  which they are not faster than the dominant pole is refused.
* Range (default throttle, h = 1 ms): the supply check refuses T_set below about 0.1 s. For
  T_set >= 0.35 s the dominant poles are slower than the plant's mechanical pole (-52.6 rad/s)
  and the placement needs Kd < 0 (the loop removes damping); such designs are returned
  as computed (the gains are in the design record). For T_set >= 2.8 s it would need
  Kp <= 0, and the design is refused with a ``settling_time_s`` error (use the PI baseline
  instead).
* Derivative filter: ``Tf = 1 / (r p)`` with ``r = spec.pole_ratio``, default 10 (a decade
  faster than the dominant poles). Larger ``r`` moves the remaining poles left but passes
  more sensor noise (the noise gain is ``Kd / (h + Tf)``).

Every the design record records the designed gains, the closed-loop poles computed as eigenvalues
of the actual discrete loop (ZOH 3rd-order plant and the controller's own matrices,
``discrete_poles``) and their images ``log(z)/h`` (``continuous_poles``), and the 5 %
settling time of a step of that discrete loop (``achieved_settling_time_s``). The ideal
response is the 3rd-order multiple-pole response (``ideal_order = 3``).

Implementation (discrete states of the IPD): ``I`` the integral of the error
(``I[k+1] = I[k] + h (r - y)``), ``yf`` the low-passed angle
(``yf[k+1] = a yf[k] + (1 - a) y[k]``), so that the filtered derivative is
``(y - yf) / (h + Tf)``::

    u = Ki I - Kp y - Kd (y - yf) / (h + Tf)

Anti-windup: conditional integration of ``I`` by the LTI kernel (the integrator holds
while the output is limited and the error would drive it further into the limit).
The kernel starts every state at zero. The standard scenarios start the plate at 0 rad,
where that is consistent; a plate at rest elsewhere sees a derivative transient in the
first samples (``yf`` starts at 0): from 0.2 rad it holds -12 V for a few milliseconds and
the plate dips to about 0.02 rad before it is caught.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..measures import settling_time
from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import check_controllable, check_supply, dodds_pole, zoh_model
from .common import closed_loop as common_closed_loop
from .lti import LtiMatrices, lti_design
from .record import DesignRecord

__all__ = [
    "DEFAULT_FILTER_RATIO",
    "DOMINANT_ORDER",
    "INFO",
    "PidGains",
    "design",
    "design_feedback",
    "loop_info",
    "prefilter_matrices",
]

#: Derivative-filter pole over the dominant pole (``spec.pole_ratio`` overrides it).
DEFAULT_FILTER_RATIO = 10.0
#: Number of dominant poles placed (one per gain Ki, Kp, Kd).
DOMINANT_ORDER = 3

DISCRETISATION = (
    "gains placed on the discrete loop: ZOH 3rd-order plant, forward-Euler integrator, "
    "backward-Euler derivative filter"
)


@dataclass(frozen=True)
class PidGains:
    """Feedback gains of the PID-type structures and what the design based them on.

    Attributes
    ----------
    kp, ki, kd : float
        Proportional [V/rad], integral [V/(rad s)] and derivative [V s/rad] gains.
    tf : float
        Derivative filter time constant [s].
    a : float
        Discrete pole of the backward-Euler derivative filter, ``Tf / (h + Tf)``.
    h : float
        Sample time [s].
    dominant_rate_rad_s : float
        ``p`` [rad/s], positive: the dominant closed-loop poles lie at ``s = -p`` (triple).
    filter_ratio : float
        ``1 / (Tf p)``.
    char_poly : ndarray
        Discrete closed-loop characteristic polynomial (degree 5, monic).
    remaining_poles : ndarray
        The two closed-loop poles the structure places (s-plane, ``log(z)/h``).
    """

    kp: float
    ki: float
    kd: float
    tf: float
    a: float
    h: float
    dominant_rate_rad_s: float
    filter_ratio: float
    char_poly: np.ndarray
    remaining_poles: np.ndarray

    @property
    def cd(self) -> float:
        """Gain ``1 / (h + Tf)`` of the discrete filtered derivative."""
        return 1.0 / (self.h + self.tf)

    def feedback_numerator(self) -> np.ndarray:
        """Numerator of ``F(z)`` over the denominator ``(z - 1)(z - a)`` (highest power first)."""
        za = np.array([1.0, -self.a])
        z1 = np.array([1.0, -1.0])
        return np.polyadd(
            np.polyadd(self.ki * self.h * za, self.kp * np.polymul(z1, za)),
            self.kd * self.cd * np.polymul(z1, z1),
        )

    def as_extras(self) -> dict[str, Any]:
        """The gains and filter as :attr:`DesignRecord.extras` entries."""
        return {
            "Kp [V/rad]": self.kp,
            "Ki [V/(rad s)]": self.ki,
            "Kd [V s/rad]": self.kd,
            "Tf [s]": self.tf,
            "filter_ratio": self.filter_ratio,
            "remaining_poles": self.remaining_poles,
        }


def _plant_polynomials(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, ...]:
    """``th/v = Np(z)/Dp(z)`` of the ZOH model: ``Dp = det(zI - A)``,
    ``Np = det(zI - A + B C) - det(zI - A)`` (no direct feedthrough)."""
    dp = np.real(np.poly(Ad))
    nump = np.real(np.poly(Ad - Bd @ C.reshape(1, -1))) - dp
    return nump, dp


def design_feedback(params: ThrottleParams, spec: DesignSpec) -> PidGains:
    """Gains ``Kp, Ki, Kd`` and filter ``Tf`` of the shared PID-type feedback loop.

    Parameters
    ----------
    params : ThrottleParams
        Plant parameters (the full 3rd-order model is used).
    spec : DesignSpec
        ``settling_time_s`` (dominant triple pole by Dodds' formula), ``sample_time_s``,
        ``pole_ratio`` (derivative filter pole over the dominant pole; default 10).

    Returns
    -------
    PidGains

    Raises
    ------
    DesignError
        ``settling_time_s`` beyond the supply or the structure, ``model`` not controllable
        or not observable from the angle.
    """
    settling_s = spec.settling_time_s
    h = spec.sample_time_s
    check_supply(params, settling_s)
    Ad, Bd, C = zoh_model(params, h)
    check_controllable(Ad, Bd)
    nump, dp = _plant_polynomials(Ad, Bd, C)
    if np.max(np.abs(nump)) <= 1e-12 * np.max(np.abs(dp)):
        raise DesignError("model: the angle does not respond to the voltage")
    p = dodds_pole(DOMINANT_ORDER, settling_s)
    ratio = DEFAULT_FILTER_RATIO if spec.pole_ratio is None else float(spec.pole_ratio)
    tf = 1.0 / (ratio * p)
    a = tf / (h + tf)
    cd = 1.0 / (h + tf)
    za = np.array([1.0, -a])
    z1 = np.array([1.0, -1.0])
    base = np.polymul(np.polymul(z1, za), dp)
    cols = [
        np.polymul(nump, h * za),  # Ki
        np.polymul(nump, np.polymul(z1, za)),  # Kp
        np.polymul(nump, cd * np.polymul(z1, z1)),  # Kd
    ]
    deg = base.size - 1
    cols = [np.concatenate([np.zeros(deg + 1 - c.size), c]) for c in cols]
    z0 = math.exp(-p * h)
    # A(z0) = A'(z0) = A''(z0) = 0, evaluated in w = z - z0 for conditioning
    m = np.array([[_taylor(c, z0, d) for c in cols] for d in range(DOMINANT_ORDER)])
    rhs = -np.array([_taylor(base, z0, d) for d in range(DOMINANT_ORDER)])
    scale = np.max(np.abs(m), axis=0)
    try:
        g = np.linalg.solve(m / scale, rhs) / scale
    except np.linalg.LinAlgError:
        raise DesignError("model: the PID-type gains are not determined (singular)") from None
    ki, kp, kd = (float(v) for v in g)
    if kp <= 0.0 or ki <= 0.0:
        raise DesignError(
            f"settling_time_s: {settling_s} s is too slow for the PID-type structure on this plant "
            f"(the dominant triple pole at -{p:.3g} rad/s would need Kp = {kp:.3g} V/rad, "
            f"Ki = {ki:.3g} V/(rad s)); choose a shorter settling time"
        )
    char = base + ki * cols[0] + kp * cols[1] + kd * cols[2]
    rest, _ = np.polydiv(char, np.poly([z0] * DOMINANT_ORDER))
    zr = np.roots(rest)
    if np.any(np.abs(zr) >= z0):
        culprit = "settling_time_s" if spec.pole_ratio is None else "pole_ratio"
        raise DesignError(
            f"{culprit}: {settling_s} s cannot be met by the PID-type structure on this plant "
            f"(its remaining closed-loop poles z = {np.round(zr, 4)} would not lie inside the "
            f"dominant pole z0 = {z0:.4f} with the derivative filter {ratio:g} times faster); "
            "choose another settling time or a larger pole_ratio"
        )
    return PidGains(
        kp=kp,
        ki=ki,
        kd=kd,
        tf=tf,
        a=a,
        h=h,
        dominant_rate_rad_s=p,
        filter_ratio=ratio,
        char_poly=char,
        remaining_poles=_to_s(zr, h),
    )


def _taylor(c: np.ndarray, z0: float, d: int) -> float:
    """``d``-th Taylor coefficient of the polynomial ``c`` about ``z0`` (``c^(d)(z0)/d!``)."""
    return float(np.polyval(np.polyder(c, d), z0) if d else np.polyval(c, z0)) / math.factorial(d)


def _to_s(z: np.ndarray, h: float) -> np.ndarray:
    """s-plane images ``log(z)/h``, slowest first."""
    s = np.log(np.asarray(z, dtype=complex)) / h
    s = s[np.lexsort((s.imag, -s.real))]
    return np.real_if_close(s, tol=1e6)


def prefilter_matrices(
    zeros_poly: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Reference precompensator ``P(z) = g z^2 / Z(z)`` with unit DC gain.

    ``Z(z) = z^2 + c1 z + c2`` is the monic polynomial of the two closed-loop zeros to cancel;
    ``g = Z(1)``. ``z^2`` in the numerator makes ``P`` the backward-Euler image of a
    continuous 2nd-order lag (no added delay). Direct form, states ``q1 = w[k-1]``,
    ``q2 = w[k-2]`` of the filtered demand ``w``::

        w[k] = -c1 q1 - c2 q2 + g r[k]

    Returns
    -------
    A, b, c, d
        ``q[k+1] = A q[k] + b r[k]`` and ``w[k] = c q[k] + d r[k]``.
    """
    zp = np.asarray(zeros_poly, float)
    zp = zp / zp[0]
    if zp.size != 3:
        raise DesignError("model: the precompensator needs exactly two zeros to cancel")
    roots = np.roots(zp)
    if np.any(np.abs(roots) >= 1.0):
        raise DesignError(
            f"settling_time_s: the closed-loop zeros z = {np.round(roots, 4)} lie outside the "
            "unit circle; a precompensator cannot cancel them"
        )
    c1, c2 = float(zp[1]), float(zp[2])
    g = float(np.polyval(zp, 1.0))
    c = np.array([-c1, -c2])
    A = np.vstack([c, [1.0, 0.0]])
    b = np.array([g, 0.0])
    return A, b, c, g


def closed_loop(
    params: ThrottleParams, h: float, m: Mapping[str, Any]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unsaturated discrete closed loop ``X[k+1] = Acl X + Bcl r``, ``th = Ccl X``.

    ``X = [i, w, th, controller states]`` (:func:`~throttlelab.controllers.common.closed_loop`
    on the ZOH 3rd-order model and the LTI-kernel matrices ``m``; ``u0`` is an input, not a
    pole, and is left out).
    """
    Ad, Bd, _ = zoh_model(params, h)
    return common_closed_loop(Ad, Bd, *(m[k] for k in ("A", "B", "E", "C", "D")))


def loop_info(
    params: ThrottleParams,
    spec: DesignSpec,
    m: Mapping[str, Any],
    gains: PidGains,
    *,
    extras: dict[str, Any] | None = None,
) -> DesignRecord:
    """Design record computed from the actual discrete loop of the matrices ``m``.

    Poles: eigenvalues of :func:`closed_loop`; achieved settling time: 5 % settling time of
    its unit step response (samples at ``k h``, the final value its DC gain). ``extras``
    are added to the gains in :attr:`DesignRecord.extras`.
    """
    h = spec.sample_time_s
    Acl, Bcl, Ccl = closed_loop(params, h, m)
    z = np.linalg.eigvals(Acl)
    s = np.log(z.astype(complex)) / h
    order = np.lexsort((s.imag, -s.real))
    z, s = z[order], s[order]
    if np.any(np.abs(z) >= 1.0):  # pragma: no cover - the design refuses such loops
        raise DesignError(f"settling_time_s: the designed loop is unstable (z = {z})")
    slowest = float(np.min(-s.real))
    n = int(min(max(12.0 / slowest, 6.0 * spec.settling_time_s) / h, 2_000_000)) + 1
    x = np.zeros(Acl.shape[0])
    y = np.empty(n)
    for k in range(n):
        y[k] = Ccl @ x
        x = Acl @ x + Bcl
    dc = float(Ccl @ np.linalg.solve(np.eye(Acl.shape[0]) - Acl, Bcl))
    t = np.arange(n) * h
    settling_s = settling_time(t, y, t_step=0.0, initial=0.0, final=dc)
    return DesignRecord(
        placement="partial",
        model_order=3,
        ideal_order=DOMINANT_ORDER,
        achieved_settling_time_s=float(settling_s),
        continuous_poles_rad_s=np.real_if_close(s, tol=1e6),
        discrete_poles=np.real_if_close(z, tol=1e6),
        dominant_pole_s_plane_rad_s=-gains.dominant_rate_rad_s,
        tunables=("settling_time_s", "pole_ratio"),
        extras={**gains.as_extras(), "discretisation": DISCRETISATION, **(extras or {})},
    )


STATE_NAMES = ("integral of error [rad s]", "filtered angle [rad]")


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Design the IPD controller for ``spec.settling_time_s`` (see the module docstring)."""
    g = design_feedback(params, spec)
    h, a, cd = g.h, g.a, g.cd
    m = LtiMatrices(
        A=np.array([[1.0, 0.0], [0.0, a]]),
        B=np.array([[h, -h, 0.0], [0.0, 1.0 - a, 0.0]]),
        E=np.zeros(2),
        C=np.array([g.ki, g.kd * cd]),
        D=np.array([0.0, -g.kp - g.kd * cd, 0.0]),
    )
    record = loop_info(params, spec, m, g)
    return lti_design(
        "ipd", spec, **m, v_max=params.v_max, aw=0, state_names=STATE_NAMES, record=record
    )


INFO = ControllerInfo.listed("ipd", design)
