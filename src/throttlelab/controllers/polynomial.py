"""Polynomial (pole-assignment, Diophantine) controllers with an extra integrator.

Ids ``poly`` (designed on the full 3rd-order model, pole-group ratio 40), ``poly-2nd``
(designed on the reduced 2nd-order model that neglects ``La``, ratio 60) and
``poly-2nd-r16`` (reduced model, ratio 16, default settling time 0.2 s).

Structure
---------
The two-degree-of-freedom (RST) controller

    R(z) u = T(z) r - S(z) y,        R(z) = (z - 1) R1(z),

acts on the demand ``r`` and the measured angle ``y``; the factor ``(z - 1)`` is the extra
integrator that removes constant errors (spring pre-load, load torque). The current is
not used.

Design equations
----------------
The design model is the exact zero-order-hold discretisation of the linear throttle
(:func:`~throttlelab.controllers.common.zoh_model`, order ``n = 3`` or ``n = 2``) at the
controller sample time ``h``, written as ``y/u = B(z)/A(z)`` with ``A`` monic of degree
``n`` and ``B`` of degree ``n - 1`` (one sample of relative degree, ZOH). With the
integrator moved into the plant, ``A1(z) = (z - 1) A(z)`` (degree ``n + 1``), the
closed-loop polynomial is fixed by the Diophantine equation

    A1(z) R1(z) + B(z) S(z) = Acl(z),     deg R1 = n - 1 (monic),  deg S = n,

i.e. ``A R + B S = Acl`` with ``deg Acl = 2n``. Its ``2n`` unknown coefficients solve a
square linear system whose matrix is the Sylvester matrix of ``A1`` and ``B``; it is
singular exactly when ``A1`` and ``B`` share a factor (a plant pole cancelled by a zero,
or a zero at ``z = 1``). Its conditioning is checked after scaling both polynomials to
unit norm; a (numerically) singular matrix raises ``DesignError("model: ...")``.

The controller is then proper with ``deg R = deg S = n``: the voltage ``u[k]`` uses
``y[k]`` (no computational delay is assumed, as in the other controllers of the kernel).

Pole choice (robust pole placement, two groups)
------------------------------------------------
``Acl = Am(z) Ao(z)``:

* ``Am``: the *dominant* group, ``n + 1`` poles (plant plus integrator) at the
  ``(n + 1)``-fold pole ``-p`` of the exact settling-time formula
  (:func:`~throttlelab.pole_choice.exact_pole`, ``p T_set = P^-1(n + 1, 0.95)``);
* ``Ao``: the *fast* group, ``n - 1`` poles at ``-r p`` with the pole-group ratio ``r``
  (``spec.pole_ratio``; default 40 for ``poly``, 60 for ``poly-2nd``, 16 for
  ``poly-2nd-r16``). In the observer interpretation of the RST controller these are the
  poles of the minimal-order (``n - 1``) observer that a proper controller measuring only
  the angle implies.

Both groups are placed in ``z`` as the exact images ``z = exp(s h)``, so on the design
model the discrete closed-loop poles are exact. ``ideal_order`` is ``n + 1``.

``spec.poles_rad_s`` (``2n`` poles) replaces both groups: its ``n - 1`` fastest poles
(smallest ``|z|``) form ``Ao``, the others ``Am`` (choice: the fast group is the one the
reference path cancels, as in the robust set). A split that would separate a complex
pair is refused, naming ``poles_rad_s``; so is a set whose ``R1`` is unstable.

Reference path (choice: ``T = t0 z Ao(z)``)
-------------------------------------------
``T`` contains the observer polynomial, so the fast group is cancelled from the demand
path and the closed loop from the demand is ``y/r = t0 z B(z) / Am(z)`` on the design model:
the dominant group alone, with the plant's (sampling) zeros ``B`` left in place (one of
them lies outside the unit circle for ``n = 3`` and must not be cancelled; at ``h = 1 ms``
they barely change the response). The extra factor ``z`` removes the one-sample delay a
``T`` of lower degree than ``R`` would add. ``t0 = S(1)/Ao(1)`` gives unit DC gain from
``r`` to ``y`` exactly (``R(1) = 0``), also on a plant other than the design model.

Realisation and anti-windup (choice: explicit integrator, conditional integration)
---------------------------------------------------------------------------------
``1/R`` is split at its ``(z - 1)`` factor (partial fractions, exact because
``T(1) = S(1)``)::

    u = KI/(z - 1) (r - y) + (QT(z) r - QS(z) y) / R1(z),     KI = S(1)/R1(1),
    QS = (S - KI R1)/(z - 1),   QT = (T - KI R1)/(z - 1)      (exact quotients).

State 0 of the LTI kernel is the integrator ``I[k+1] = I[k] + KI (r - y)`` (output gain
1), protected by the kernel's conditional integration (``aw = 0``: while the voltage is
limited, an update that would drive it further into the limit is skipped); states
``1 .. n-1`` realise the biproper ``[QT, -QS]/R1`` in observable canonical form. The
current input is unused and ``E = 0``. The transfer functions are exactly those of
``R u = T r - S y``, so the linear closed loop is unchanged.

This needs a stable ``R1`` (the controller's poles other than the integrator): a
controller with unstable poles, once the plate is held at a hard stop or by stiction,
runs away into the voltage limits and locks up there. Such designs (low pole-group
ratios with slow settling times) are refused, naming ``pole_ratio``.

The alternative, the Astrom-Wittenmark form ``Aaw u = T r - S y + (Aaw - R) v`` with
``v = sat(u)`` fed back through ``E`` (``Aaw = z Ao``), was tried and rejected: it is
equivalent for large steps and stuck plates, but with 5 mV sensor noise ``poly`` clips
the noisy voltage on one side only, every clip is lost from the integral memory kept in
past ``v``, and the angle wandered by up to 0.18 rad (the explicit integrator: 2 mrad).

Reduced-model designs
---------------------
``poly-2nd`` and ``poly-2nd-r16`` design ``R, S, T`` on the 2nd-order ZOH model and run
on the 3rd-order plant: the actual closed loop has ``3 + 2 = 5`` poles, the roots of
``A3 R + B3 S``, which differ from the four designed ones because the model omits the
electrical pole (on the default throttle the dominant triple splits into a lightly
damped pair and a faster real pole; the settling time stays within 1 % of the
specification). ``record.extras["designed_discrete_poles"]`` holds the designed set (on the
design model), ``record.discrete_poles`` the eigenvalues of the actual closed loop with
the full ZOH plant. ``record.continuous_poles_rad_s`` holds the *designed* s-plane poles (as
for every design); the s-plane images ``log(z)/h`` of the actual loop are in
``record.extras["actual_continuous_poles"]`` (a negative real ``z`` maps to ``Im s = pi/h``).
For ``poly``, ``discrete_poles`` are the designed images (the realised loop has them up
to round-off; ``record.extras["actual_discrete_poles"]`` holds the computed eigenvalues).

Refusals (``DesignError``)
--------------------------
* ``settling_time_s``: the supply cannot follow the ideal response on the design step
  (:func:`~throttlelab.controllers.common.check_supply`).
* ``model``: singular Sylvester matrix (common factor); or, for the reduced designs, a
  loop that is unstable with the full plant (an electrical lag too slow to neglect at this
  settling time; lowering the pole-group ratio does not cure it).
* ``pole_ratio``: ``R1`` has roots on or outside the unit circle (see above).
* ``sample_time_s``: with a very short sample time the shift-operator coefficients of
  the 6th-order closed-loop polynomial cannot hold the clustered poles near ``z = 1``
  (a 4-fold pole moves by about the 4th root of the round-off): the full-model design
  is refused when its realised loop is unstable or its sampled step response differs
  by more than 1 % from the designed ``t0 z B / Am``. At ``T_set = 0.1 s`` this happens
  from about ``h = 2e-5 s`` down; ``h = 5e-5 s`` works.

``achieved_settling_time_s`` is the 5 % settling time of the unit step response of the
sampled-data loop (controller + full 3rd-order linear plant, plant output evaluated
between the samples as well).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..measures import settling_time
from ..params import ThrottleParams
from ..pole_choice import exact_pole
from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
from .common import check_supply, zoh_model
from .lti import lti_design
from .poles import pole_set
from .record import DesignRecord
from .rst import discrete_tf, realise, solve_diophantine

__all__ = [
    "INFO",
    "INFO_2ND",
    "INFO_2ND_R16",
    "closed_loop_matrices",
    "design",
    "design_2nd",
    "design_2nd_r16",
    "discrete_tf",
    "solve_diophantine",
]

DEFAULT_RATIO = {"poly": 40.0, "poly-2nd": 60.0, "poly-2nd-r16": 16.0}

#: Plant sub-steps per sample when the achieved settling time is computed.
_SUBSTEPS = 10


def closed_loop_matrices(
    params: ThrottleParams, h: float, mats: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Unsaturated closed loop of an LTI-kernel controller and the 3rd-order ZOH plant.

    Parameters
    ----------
    params : ThrottleParams
        The plant.
    h : float
        Controller sample time [s].
    mats : dict
        Controller matrices ``A, B, E, C, D`` (inputs ``[ref, angle, current]``).

    Returns
    -------
    acl, bcl : ndarray
        ``[x; xc][k+1] = acl [x; xc][k] + bcl r[k]`` (plant states ``[i, w, th]`` first).
    u_x, u_r : ndarray
        The voltage ``u = u_x @ [x; xc] + u_r r``.
    """
    ad, bd, cp = zoh_model(params, h)
    bd = bd[:, 0]
    cp = cp.reshape(-1)
    ak, bk, ek, ck, dk = (np.asarray(mats[k], float) for k in ("A", "B", "E", "C", "D"))
    nc = ak.shape[0]
    e_i = np.array([1.0, 0.0, 0.0])
    # measurement map m = [r, th, i] = M_x x + M_r r
    m_x = np.vstack([np.zeros(3), cp, e_i])
    m_r = np.array([1.0, 0.0, 0.0])
    u_x = np.concatenate([dk @ m_x, ck])
    u_r = float(dk @ m_r)
    acl = np.zeros((3 + nc, 3 + nc))
    acl[:3, :] = np.outer(bd, u_x)
    acl[:3, :3] += ad
    acl[3:, :3] = bk.reshape(nc, 3) @ m_x
    acl[3:, 3:] = ak
    acl[3:, :] += np.outer(ek, u_x)
    bcl = np.concatenate([bd * u_r, bk.reshape(nc, 3) @ m_r + ek * u_r])
    return acl, bcl, u_x, np.array(u_r)


def _sampled_data_settling(
    params: ThrottleParams, h: float, mats: dict[str, Any], poles_z: np.ndarray, ts_hint: float
) -> tuple[float, np.ndarray]:
    """5 % settling time [s] of the unit step of the sampled-data loop (linear plant).

    The loop is advanced exactly at the samples; the plant angle between the samples
    comes from the ZOH solution over ``_SUBSTEPS`` sub-intervals. Also returns the angle
    at the samples (``inf`` and an empty array for an unstable loop).
    """
    acl, bcl, u_x, u_r = closed_loop_matrices(params, h, mats)
    mag = np.abs(poles_z)
    if np.any(mag >= 1.0):
        return math.inf, np.zeros(0)
    slowest = -math.log(float(np.max(mag))) / h  # rad/s
    horizon = min(max(8.0 * ts_hint, 12.0 / slowest), 60.0)
    n_k = int(math.ceil(horizon / h))
    x = np.zeros(acl.shape[0])
    xs = np.empty((n_k, acl.shape[0]))
    for k in range(n_k):
        xs[k] = x
        x = acl @ x + bcl
    u = xs @ u_x + u_r
    sub = h / _SUBSTEPS
    ad_s, bd_s, cp = zoh_model(params, sub)
    cp = cp.reshape(-1)
    y = np.empty((n_k, _SUBSTEPS))
    phi = np.eye(3)
    gam = np.zeros(3)
    for j in range(_SUBSTEPS):
        y[:, j] = xs[:, :3] @ (cp @ phi) + u * (cp @ gam)
        gam = ad_s @ gam + bd_s[:, 0]
        phi = ad_s @ phi
    t = (np.arange(n_k)[:, None] * h + np.arange(_SUBSTEPS)[None, :] * sub).ravel()
    return settling_time(t, y.ravel(), t_step=0.0, initial=0.0, final=1.0), y[:, 0].copy()


# --------------------------------------------------------------------------- design
def _design_step(num: np.ndarray, den: np.ndarray, n_k: int) -> np.ndarray:
    """Unit step response of ``num(z)/den(z)`` (deg num <= deg den) at ``k = 0 .. n_k-1``."""
    from scipy import signal  # here, not at import: scipy.signal costs ~1 s of start-up

    den = np.asarray(den, float)
    num = np.concatenate([np.zeros(len(den) - len(num)), np.asarray(num, float)])
    return signal.lfilter(num, den, np.ones(n_k))


def _round_off_error(h: float, worst: float) -> DesignError:
    return DesignError(
        f"sample_time_s: {h:g} s is too short for a shift-operator polynomial design with these "
        f"poles (coefficient round-off moves the realised poles, largest |z| = {worst:.6f}); "
        "use a longer sample time"
    )


def _groups(s_all: np.ndarray, n: int, cid: str) -> tuple[np.ndarray, np.ndarray]:
    """An explicit set split into the dominant ``n + 1`` and the fast ``n - 1`` poles."""
    order = np.argsort(-np.real(s_all), kind="stable")  # slowest first
    s_all = s_all[order]
    s_dom, s_fast = s_all[: n + 1], s_all[n + 1 :]
    for group in (s_dom, s_fast):
        if np.iscomplexobj(group):
            poly = np.poly(group)
            if np.max(np.abs(poly.imag)) > 1e-9 * np.max(np.abs(poly)):
                raise DesignError(
                    f"poles_rad_s: {cid} cancels its {n - 1} fastest poles from the demand "
                    f"path; the split after the {n + 1} slowest separates a complex pair "
                    f"({s_fast[0]:.6g}); move that pair into one group"
                )
    return s_dom, s_fast


def _design(params: ThrottleParams, spec: DesignSpec, cid: str, reduced: bool) -> ControllerDesign:
    custom = spec.poles_rad_s is not None
    if not custom:
        check_supply(params, spec.settling_time_s)
    h = spec.sample_time_s
    ratio = DEFAULT_RATIO[cid] if spec.pole_ratio is None else float(spec.pole_ratio)
    ad, bd, cp = zoh_model(params, h, reduced=reduced)
    b, a = discrete_tf(ad, bd, cp)
    n = len(a) - 1
    p = exact_pole(n + 1, spec.settling_time_s)
    s_dom = np.full(n + 1, -p)
    s_fast = np.full(n - 1, -ratio * p)
    s_design, custom = pole_set(spec, np.concatenate([s_dom, s_fast]), cid)
    if custom:
        s_dom, s_fast = _groups(s_design, n, cid)
        s_design = np.concatenate([s_dom, s_fast])
    z_dom = np.exp(s_dom * h)
    z_fast = np.exp(s_fast * h)
    am = np.real(np.poly(z_dom))
    ao = np.real(np.poly(z_fast))
    acl = np.polymul(am, ao)
    r1, s = solve_diophantine(a, b, acl)
    r = np.polymul([1.0, -1.0], r1)
    t0 = float(np.polyval(s, 1.0) / np.polyval(ao, 1.0))
    t_poly = t0 * np.append(ao, 0.0)  # T = t0 z Ao(z)
    r1_roots = np.roots(r1)
    if np.max(np.abs(r1_roots)) >= 1.0 and custom:
        raise DesignError(
            f"poles_rad_s: these poles give a controller with unstable poles (R1 roots up to "
            f"|z| = {np.max(np.abs(r1_roots)):.3f}); with the plate held at a stop or by "
            "stiction such a controller locks up at the voltage limits; move the fast group "
            "further left"
        )
    if np.max(np.abs(r1_roots)) >= 1.0:
        raise DesignError(
            f"pole_ratio: {ratio:g} gives a controller with unstable poles (R1 roots up to "
            f"|z| = {np.max(np.abs(r1_roots)):.3f}); with the plate held at a stop or by "
            "stiction such a controller locks up at the voltage limits; raise the pole-group "
            "ratio (or shorten the settling time)"
        )
    mats, state_names = realise(r1, s, t_poly)
    acl_m, _, _, _ = closed_loop_matrices(params, h, mats)
    z_actual = np.linalg.eigvals(acl_m)
    z_designed = np.concatenate([z_dom, z_fast])
    worst = float(np.max(np.abs(z_actual)))
    if not reduced and worst >= 1.0:
        raise _round_off_error(h, worst)
    if reduced and worst >= 1.0:
        raise DesignError(
            f"model: the loop designed on the reduced 2nd-order model is unstable with the full "
            f"plant (largest |z| = {worst:.4f}): the neglected electrical lag is too slow for "
            "this settling time; design on the full model ('poly') or ask for a slower loop"
        )
    achieved, y_k = _sampled_data_settling(params, h, mats, z_actual, spec.settling_time_s)
    if not reduced:
        # the designed loop from the demand, t0 z B(z) / Am(z), at the same samples
        y_design = _design_step(t0 * np.append(b, 0.0), am, max(y_k.size, 1))
        if np.max(np.abs(y_k - y_design)) > 0.01:
            raise _round_off_error(h, worst)
    z_actual = z_actual[np.argsort(-np.abs(z_actual))]
    s_actual = np.log(z_actual.astype(complex)) / h
    z_report = z_actual if reduced else z_designed
    record = DesignRecord(
        placement="full",
        model_order=n,
        ideal_order=n + 1,
        achieved_settling_time_s=float(achieved),
        continuous_poles_rad_s=s_design,
        discrete_poles=z_report,
        designed_continuous_poles_rad_s=s_design,
        placed_poles_rad_s=s_design,
        dominant_pole_s_plane_rad_s=None if custom else -p,
        pole_ratio=None if custom else ratio,
        tunables=("poles_rad_s",) if custom else ("settling_time_s", "pole_ratio"),
        extras={
            "designed_discrete_poles": z_designed,
            "actual_discrete_poles": z_actual,
            "actual_continuous_poles": s_actual,
            "R": r,
            "S": s,
            "T": t_poly,
            "Ao": ao,
            "Am": am,
            "plant_num": b,
            "plant_den": a,
            "t0": t0,
            "anti_windup": "explicit integrator state 0, conditional integration",
            "KI [V/(rad sample)]": float(mats["B"][0, 0]),
        },
    )
    return lti_design(
        cid,
        spec,
        A=mats["A"],
        B=mats["B"],
        E=mats["E"],
        C=mats["C"],
        D=mats["D"],
        v_max=params.v_max,
        aw=0,
        state_names=state_names,
        record=record,
    )


def design(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """``poly``: RST controller with integrator on the full 3rd-order model (ratio 40)."""
    return _design(params, spec, "poly", reduced=False)


def design_2nd(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """``poly-2nd``: RST controller with integrator on the reduced 2nd-order model (ratio 60)."""
    return _design(params, spec, "poly-2nd", reduced=True)


def design_2nd_r16(params: ThrottleParams, spec: DesignSpec) -> ControllerDesign:
    """``poly-2nd-r16``: reduced-model RST controller, pole-group ratio 16."""
    return _design(params, spec, "poly-2nd-r16", reduced=True)


INFO = ControllerInfo.listed("poly", design)

INFO_2ND = ControllerInfo.listed("poly-2nd", design_2nd)

INFO_2ND_R16 = ControllerInfo.listed("poly-2nd-r16", design_2nd_r16)
