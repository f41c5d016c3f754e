"""Sliding-mode controllers: ``smc-integrator`` and ``smc-boundary`` (nonlinear kernel).

Both are nonlinear, so they run on their own compiled kernel (:data:`KIND` = 3) instead of
the discrete LTI kernel. Sign convention: the switching function ``S`` [rad] is positive when
the plate must move towards larger angles, and a positive switching term asks for a positive
voltage (the literature's ``u = -K sat(s/phi)`` with ``s = -S``).

Sliding surface
---------------
Design model: the reduced 2nd-order model ``th'' = b v - a1 th' - a0 th`` (``La`` neglected;
the electrical pole, about -950 rad/s, is 20 times faster than the sliding dynamics and is
left as unmodelled fast dynamics). Each structure adds one integrator, so the relative degree
from the signal the switching acts on to the angle is 3 and the surface holds the angle (or
the integral of its error) and two derivatives. The sliding mode ``S = 0`` is then of order
**2** (two surface poles), and the surface is chosen so that the angle follows the
settling-time formula with a double pole (exact formula, :func:`~throttlelab.pole_choice.
exact_pole`, 47.4 rad/s at ``T_set`` = 0.1 s)::

    p = P^-1(2, 0.95) / T_set,          theta / ref = p^2 / (s + p)^2

``record.continuous_poles_rad_s`` = ``[-p, -p]`` and ``record.discrete_poles`` = their images
``exp(-p h)`` are these designed sliding dynamics.

``smc-integrator`` (thesis 4.9.3/4.9.4: practicable SMC with control-smoothing integrator and
variable gain to minimise chatter for small errors)::

    S = ref - th - (2/p) w^ - a^ / p^2
    u[k] = clip(u[k-1] + h K sgn(S[k]), +/- v_max)        (the voltage is continuous)
    K = K_min + (K_max - K_min) min(1, |ref - th| / e_K),   K_min = 0.001 K_max

``S = 0`` is ``th + (2/p) th' + th''/p^2 = ref``: the ideal response of order 2, exactly, in
ideal sliding. A demand step throws ``S`` off zero; the reaching phase at the full rate
``K_max`` lasts a few ms on a 0.1 rad step. Units: ``K`` is an integrator *rate*, V/s; the
thesis' "maximum gain 700" and "fixed gain 300" are read as 700 V/s and 300 V/s (the steepest
slope of the armature voltage). ``switching_gain_V`` sets ``K_max`` (default 700) and is
taken in V/s for this id. Variable gain (choices made here): full gain above the error
``e_K``, falling linearly with the error below, to a floor of 0.1 % of ``K_max``. The fall
matters: a discrete sign law makes the voltage step by ``K h`` every sample, and through
the current (``a^`` uses it) that makes ``S`` chatter by ``dS(K) = (Kt/Jx) K h
(1 - exp(-Ra h/La)) / (Ra p^2)`` (:func:`switching_chatter`). With a constant small gain
(10 %) the loop sat in a 0.5 mrad dead band around ``S = 0``; with ``K`` proportional to the
error and ``e_K = 2 dS(K_max)`` (0.048 rad by default) the chatter stays below the error
and the error converges, for every settling time. The integrator is clipped at
``+/- v_max`` (no wind-up). Integral action: at rest ``S = ref - th`` and the integrator
moves until its sign flips: constant loads leave no error. ``boundary_layer`` (optional;
default: none, pure ``sgn``) replaces ``sgn(S)`` by ``sat(S / phi)``.

``smc-boundary`` (thesis Fig. 4.180: boundary-layer SMC with an integrator in the forward
path and measurement-noise filtering)::

    z[k+1] = z[k] + h (ref - th)                (forward-path integrator, anti-windup)
    S = c0 z - th - c1 w^,      v = K sat(S / phi)

The demand enters through the integrator only (as in an I-PD structure), so a demand step
does not throw the state out of the layer and adds no closed-loop zero. In ideal sliding,
``S = 0`` gives ``theta/ref = c0 / (c1 s^2 + s + c0)`` (the formula for ``c0 = p/2``,
``c1 = 1/(2p)``). Inside the layer the law is linear, ``v = (K/phi) S``, and with a finite
layer gain these ideal coefficients would leave the two slow poles off ``-p``; the surface
is therefore designed for the loop inside the layer: ``c0, c1`` are solved (two linear
equations, the characteristic polynomial being affine in them) so that the discrete loop of
the exact ZOH 3rd-order plant, ``z`` and ``v = (K/phi) S`` has a double pole at
``exp(-p h)``; the other two poles fall where the structure puts them
(``record.extras["boundary_layer_poles"]``; about -360 +/- 340j rad/s by default). As the layer
narrows, ``c0, c1`` tend to the ideal ``p/2, 1/(2p)`` (``record.extras["ideal sliding-mode poles"]``
gives the sliding-mode poles of the designed surface). Defaults: ``K = v_max`` = 12 V
(``switching_gain_V``, V; a larger amplitude would only saturate) and ``phi = b K / (12 p^2)``
(0.054 rad at 0.1 s; ``boundary_layer``, rad). Anti-windup ("integrator with saturation"):
``z`` is held while the switching term is saturated and integrating would push ``S``
further out. Constant loads leave no error (``z`` integrates until ``th = ref``).

Derivative estimates and measurement-noise filtering (both ids)
---------------------------------------------------------------
``w^`` and ``a^`` come from a discrete observer of the mechanics driven by the measured
current (a current estimator, i.e. the prediction is corrected by the newest angle sample):
states angle, rate and a lumped disturbance torque ``d`` (spring pre-load, friction, load),
model ``Jx w' = Kt i - kv w - ks th + d``, ``d' = 0``, the current held over the sample
(exact ZOH), and ``a^ = (Kt i - kv w^ - ks th^ + d^) / Jx`` with the present current. Its
three error poles sit at the exact 3rd-order pole of ``observer_settling_time_s`` (default
``T_set / 2``: 126 rad/s at 0.1 s). Why not a pure derivative filter on the angle (tried
first: a 2nd-order state-variable filter at 10 p): its lag, in the loop of a switching law,
gave a 45 Hz, 1.3 mrad limit cycle on the linear plant and a 0.3 s settling time; the
current carries the acceleration without lag, and the estimated ``d`` makes the estimates
unbiased at rest (``w^ = a^ = 0``), which the integral action needs. The observer's own
bandwidth only filters the ADC quantisation and sensor noise (its default trades noise
against the reaction to friction changes).

Start: the observer starts at the measured angle at rest (``d^ = ks th - Kt i``); the voltage
(smoothing integrator, or ``z``) starts at the linear holding voltage ``(ks Ra/Kt) th``.
Dither ``a sin(2 pi f t)`` (``dither_amplitude_V``, ``dither_frequency_Hz``) is added to the
output before the limit, as in the LTI kernel; it does not enter the integrators.

The record also holds ``linear = False``, the observer poles, and
``achieved_settling_time_s``: the 5 % settling time of a 0.1 rad step found by running this
controller's compiled kernel against the exact ZOH model of the 3rd-order linear plant
(ideal sensor). ``placement`` is ``"full"`` when that is within 10 % of the specification
(the loop follows the formula), else ``"partial"``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from scipy import linalg

from ..linear import linear_model, reduced_model
from ..measures import settling_time
from ..params import ThrottleParams
from ..pole_choice import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import acker, check_controllable, check_supply, spring_feedforward, zoh_model
from .kernels.smc import (
    KIND,
    MODE_BOUNDARY,
    MODE_INTEGRATOR,
    N_PARAMS,
    N_STATES,
    P_DITHER_AMPLITUDE,
    P_DITHER_FREQUENCY,
    P_E_FULL,
    P_GAMMA,
    P_H,
    P_HOLD,
    P_INV_J,
    P_K_MAX,
    P_K_MIN,
    P_KS,
    P_KS_J,
    P_KT,
    P_KT_J,
    P_KV_J,
    P_LAYER,
    P_M,
    P_MODE,
    P_PHI,
    P_S_ACC,
    P_S_ANGLE,
    P_S_INT,
    P_S_RATE,
    P_S_REF,
    P_VMAX,
    PARAM_NAMES,
    STATE_NAMES,
    init,
    step,
)
from .record import DesignRecord

__all__ = [
    "INFO_BOUNDARY",
    "INFO_INTEGRATOR",
    "KIND",
    "PARAM_NAMES",
    "STATE_NAMES",
    "design_boundary",
    "design_integrator",
    "init",
    "step",
]

#: Order of the sliding mode (number of sliding-surface poles).
SLIDING_ORDER = 2
#: Default observer settling time as a fraction of the closed-loop settling time.
OBSERVER_RATIO = 2.0
#: smc-integrator defaults: maximum integrator rate [V/s] (thesis: 700), gain floor
#: ``K_min / K_max`` and the error [rad] from which the full gain is used.
DEFAULT_RATE_V_S = 700.0
GAIN_FLOOR = 0.001
#: The error from which the full gain is used, in multiples of the chatter of ``S`` that the
#: full gain causes (see :func:`switching_chatter`).
FULL_GAIN_CHATTER_RATIO = 2.0
#: smc-boundary default layer: ``phi = b K / (2 p LAYER_RATIO p)``.
LAYER_RATIO = 6.0
#: Step used to measure the achieved settling time on the linear plant [rad].
CHECK_STEP_RAD = 0.1


# --------------------------------------------------------------------------- design helpers
def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = a x + b u`` (single input)."""
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a * h
    big[:n, n] = b * h
    e = linalg.expm(big)
    return e[:n, :n], e[:n, n]


def observer(
    params: ThrottleParams, h: float, pole: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Current-input observer of the mechanics: ``Phi, Gamma, M`` (states th, w, d).

    Model ``th' = w``, ``Jx w' = Kt i - kv w - ks th + d``, ``d' = 0`` with the measured
    current held over the sample; the error ``x - x^`` of the predicted state obeys
    ``e[k+1] = Phi (I - M C) e[k]`` whose three eigenvalues are placed at ``exp(-pole h)``.
    """
    a = np.array(
        [
            [0.0, 1.0, 0.0],
            [-params.ks / params.Jx, -params.kv / params.Jx, 1.0 / params.Jx],
            [0.0, 0.0, 0.0],
        ]
    )
    b = np.array([0.0, params.Kt / params.Jx, 0.0])
    phi, gam = _zoh(a, b, h)
    c = np.array([1.0, 0.0, 0.0])
    ell = acker(phi.T, c, np.full(3, math.exp(-pole * h)))  # eig(Phi - L C)
    m = np.linalg.solve(phi, ell)  # L = Phi M
    return phi, gam, m


def _reduced(params: ThrottleParams) -> tuple[float, float, float]:
    """``b, a1, a0`` of the reduced model ``th'' = b v - a1 th' - a0 th``."""
    m = reduced_model(params)
    check_controllable(m.A, m.B)
    return float(m.B[0, 0]), float(-m.A[0, 0]), float(-m.A[0, 1])


def simulate_linear_step(
    design: ControllerDesign,
    params: ThrottleParams,
    *,
    size: float = CHECK_STEP_RAD,
    duration_s: float | None = None,
    torque_Nm: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the controller kernel against the exact ZOH model of the 3rd-order linear plant.

    The plant starts at rest at 0 rad, the demand steps to ``size`` at t = 0 and a constant
    torque ``torque_Nm`` acts at the plate (``Jx w' = Kt i - kv w - ks th + T``, as in the
    simulator). The controller sees the true angle and current.

    Returns
    -------
    t, angle, voltage : ndarray
        Sample instants [s], plate angle [rad] and applied voltage [V].
    """
    h = design.spec.sample_time_s
    if duration_s is None:
        duration_s = 6.0 * design.spec.settling_time_s
    n = int(round(duration_s / h)) + 1
    m = linear_model(params)
    # exact ZOH of x' = A x + B v + G T, G = (0, 1/Jx, 0): inputs (v, T) held per sample
    big = np.zeros((5, 5))
    big[:3, :3] = m.A * h
    big[:3, 3] = m.B[:, 0] * h
    big[1, 4] = h / params.Jx
    e = linalg.expm(big)
    ad, bv, bt = e[:3, :3], e[:3, 3], e[:3, 4]
    x = np.zeros(3)
    cx = np.zeros(N_STATES)
    p = design.params
    t = np.arange(n) * h
    th = np.zeros(n)
    vv = np.zeros(n)
    init(p, cx, size, 0.0, 0.0)
    for k in range(n):
        th[k] = x[2]
        v = step(p, cx, size, x[2], x[0], t[k])
        vv[k] = v
        x = ad @ x + bv * v + bt * torque_Nm
    return t, th, vv


def _common(params: ThrottleParams, spec: DesignSpec) -> tuple[float, np.ndarray, dict]:
    """Checks, sliding pole, observer; the parameter vector with its plant/observer part."""
    check_supply(params, spec.settling_time_s)
    _reduced(params)
    h = spec.sample_time_s
    p = exact_pole(SLIDING_ORDER, spec.settling_time_s)
    tso = spec.observer_settling_time_s or spec.settling_time_s / OBSERVER_RATIO
    if tso < 5 * h:
        raise DesignError(
            f"observer_settling_time_s: {tso} s is too short for the sample time {h} s "
            "(need at least 5 samples)"
        )
    wo = exact_pole(3, tso)
    phi, gam, m = observer(params, h, wo)
    tail = np.zeros(N_PARAMS)
    tail[P_KT_J], tail[P_KV_J] = params.Kt / params.Jx, params.kv / params.Jx
    tail[P_KS_J], tail[P_INV_J] = params.ks / params.Jx, 1.0 / params.Jx
    tail[P_KT], tail[P_KS] = params.Kt, params.ks
    tail[P_PHI:P_GAMMA] = phi.ravel()
    tail[P_GAMMA:P_M] = gam
    tail[P_M:N_PARAMS] = m
    poles = np.full(SLIDING_ORDER, -p)
    # DesignRecord fields shared by both ids; _finish adds placement and settling time
    info: dict[str, Any] = {
        "linear": False,
        "model_order": 2,
        "ideal_order": SLIDING_ORDER,
        "continuous_poles_rad_s": poles,
        "discrete_poles": np.exp(poles * h),
        "observer_settling_time_s": tso,
        "tunables": (
            "settling_time_s",
            "switching_gain_V",
            "boundary_layer",
            "observer_settling_time_s",
        ),
        "extras": {
            "sliding_pole [rad/s]": p,
            "observer_poles": np.full(3, -wo),
            "observer_discrete_poles": np.full(3, math.exp(-wo * h)),
        },
    }
    return p, tail, info


def _finish(
    cid: str, params: ThrottleParams, spec: DesignSpec, pvec: np.ndarray, info: dict[str, Any]
) -> ControllerDesign:
    """The design with its record: placement and settling time measured on the linear loop."""
    d = ControllerDesign(
        id=cid,
        kind=KIND,
        params=np.array(pvec, dtype=float),
        param_names=PARAM_NAMES,
        state_names=STATE_NAMES,
        spec=spec,
        record=DesignRecord(placement="partial", **info),
    )
    t, th, _ = simulate_linear_step(d, params)
    ts = float(settling_time(t, th, t_step=0.0, initial=0.0, final=CHECK_STEP_RAD))
    placement = "full" if abs(ts / spec.settling_time_s - 1.0) <= 0.10 else "partial"
    record = dataclasses.replace(d.record, achieved_settling_time_s=ts, placement=placement)
    return dataclasses.replace(d, record=record)


def _law(
    vector: np.ndarray,
    mode: float,
    params: ThrottleParams,
    spec: DesignSpec,
    *,
    s: tuple[float, float, float, float, float],
    gains: tuple[float, float, float],
    layer: float,
    hold: float,
) -> np.ndarray:
    """The parameter vector: the plant/observer part ``vector`` and the law's entries.

    ``s``: coefficients of the switching function on (ref, error integral, angle, rate,
    acceleration); ``gains``: ``K_max, K_min, e_K``; ``layer``: ``phi`` [rad] (0: sign);
    ``hold``: holding voltage per angle [V/rad].
    """
    p = vector.copy()
    p[P_MODE], p[P_VMAX], p[P_H] = mode, params.v_max, spec.sample_time_s
    p[P_DITHER_AMPLITUDE] = spec.dither_amplitude_V
    p[P_DITHER_FREQUENCY] = spec.dither_frequency_Hz
    p[P_S_REF], p[P_S_INT], p[P_S_ANGLE], p[P_S_RATE], p[P_S_ACC] = s
    p[P_K_MAX], p[P_K_MIN], p[P_E_FULL] = gains
    p[P_LAYER], p[P_HOLD] = layer, hold
    return p


# --------------------------------------------------------------------------- designs
def switching_chatter(params: ThrottleParams, h: float, c_acc: float, rate: float) -> float:
    """Chatter [rad] of ``S`` when the smoothing integrator alternates at ``rate`` [V/s].

    One sample's voltage step ``rate h`` moves the current by ``rate h (1 - exp(-Ra h/La))
    / Ra`` within the sample, which the acceleration estimate passes on to ``S`` with the
    weight ``c_acc Kt / Jx``.
    """
    di = rate * h * (1.0 - math.exp(-params.Ra * h / params.La)) / params.Ra
    return c_acc * params.Kt / params.Jx * di


def design_integrator(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """SMC with control-smoothing integrator and variable gain (see the module docstring)."""
    p, tail, info = _common(params, spec)
    k_max = DEFAULT_RATE_V_S if spec.switching_gain_V is None else spec.switching_gain_V
    k_min = GAIN_FLOOR * k_max
    phi = 0.0 if spec.boundary_layer is None else spec.boundary_layer
    a_hold, _ = spring_feedforward(params)
    c1, c2 = 2.0 / p, 1.0 / (p * p)
    chatter = switching_chatter(params, spec.sample_time_s, c2, k_max)
    e_full = FULL_GAIN_CHATTER_RATIO * chatter
    pvec = _law(
        tail,
        MODE_INTEGRATOR,
        params,
        spec,
        s=(1.0, 0.0, -1.0, -c1, -c2),
        gains=(k_max, k_min, e_full),
        layer=phi,
        hold=a_hold,
    )
    info["extras"] |= {
        "switching function": "S = ref - th - (2/p) w^ - a^/p^2 [rad]",
        "S coefficients (rate [s], acceleration [s^2])": (c1, c2),
        "K_max [V/s]": k_max,
        "K_min [V/s]": k_min,
        "full-gain error [rad]": e_full,
        "chatter of S at full gain [rad]": chatter,
        "boundary_layer [rad]": phi,
    }
    return _finish("smc-integrator", params, spec, pvec, info)


def layer_loop(params: ThrottleParams, h: float, gain: float, c0: float, c1: float) -> np.ndarray:
    """Closed-loop matrix inside the boundary layer, exact states ``[i, w, th, z]``.

    ZOH plant, ``v[k] = gain (c0 z[k] - th[k] - c1 w[k])``, ``z[k+1] = z[k] - h th[k]``
    (demand zero); the observer's own error poles come on top (separation).
    """
    ad, bd, _ = zoh_model(params, h)
    a = np.zeros((4, 4))
    a[:3, :3] = ad
    a[3, 3] = 1.0
    a[3, 2] = -h
    k = gain * np.array([0.0, -c1, -1.0, c0])
    a[:3, :] += np.outer(bd[:, 0], k)
    return a


def surface_for_layer(
    params: ThrottleParams, h: float, gain: float, p: float
) -> tuple[float, float]:
    """``c0, c1`` that give the in-layer loop (gain ``K/phi``) a double pole at ``exp(-p h)``.

    The characteristic polynomial of :func:`layer_loop` is affine in ``(c0, c1)``; the two
    conditions ``chi(zp) = chi'(zp) = 0`` are linear equations for them.
    """
    zp = math.exp(-p * h)

    def chi(c0: float, c1: float) -> np.ndarray:
        return np.real(np.poly(np.linalg.eigvals(layer_loop(params, h, gain, c0, c1))))

    base = chi(0.0, 0.0)
    cols = [np.poly1d(chi(1.0, 0.0) - base), np.poly1d(chi(0.0, 1.0) - base)]
    base_p = np.poly1d(base)
    mat = np.array([[c(zp) for c in cols], [c.deriv()(zp) for c in cols]])
    rhs = -np.array([base_p(zp), base_p.deriv()(zp)])
    c0, c1 = np.linalg.solve(mat, rhs)
    return float(c0), float(c1)


def design_boundary(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """Boundary-layer SMC with forward-path integrator and noise filter (module docstring)."""
    p, tail, info = _common(params, spec)
    b, _, _ = _reduced(params)
    h = spec.sample_time_s
    k = params.v_max if spec.switching_gain_V is None else spec.switching_gain_V
    phi_default = b * k / (2.0 * p * LAYER_RATIO * p)
    phi = phi_default if spec.boundary_layer is None else spec.boundary_layer
    c0, c1 = surface_for_layer(params, h, k / phi, p)
    z_all = np.linalg.eigvals(layer_loop(params, h, k / phi, c0, c1))
    if np.any(np.abs(z_all) >= 1.0) or c0 <= 0.0 or c1 <= 0.0:
        raise DesignError(
            f"boundary_layer: {phi:.3g} rad with switching_gain_V = {k:.3g} V (layer gain "
            f"{k / phi:.3g} V/rad) leaves no stable loop inside the layer with the designed "
            f"double pole; use a layer nearer {phi_default:.3g} rad for this gain"
        )
    a_hold, _ = spring_feedforward(params)
    pvec = _law(
        tail,
        MODE_BOUNDARY,
        params,
        spec,
        s=(0.0, c0, -1.0, -c1, 0.0),
        gains=(k, k, 0.0),
        layer=phi,
        hold=a_hold,
    )
    info["extras"] |= {
        "switching function": "S = c0 int(ref - th) - th - c1 w^ [rad]",
        "S coefficients (integral [1/s], rate [s])": (c0, c1),
        "ideal sliding-mode poles": np.roots([c1, 1.0, c0]),
        "K [V]": k,
        "boundary_layer [rad]": phi,
        "layer gain K/phi [V/rad]": k / phi,
        "boundary_layer_discrete_poles": z_all,
        "boundary_layer_poles": np.log(z_all.astype(complex)) / h,
    }
    return _finish("smc-boundary", params, spec, pvec, info)


INFO_INTEGRATOR = ControllerInfo.listed("smc-integrator", design_integrator)
INFO_BOUNDARY = ControllerInfo.listed("smc-boundary", design_boundary)
