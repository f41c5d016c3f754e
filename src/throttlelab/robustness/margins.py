"""Stability margins of the linear loops, each one verified by the closed loop's eigenvalues.

The loop is broken at the plant input (the voltage). The controller of the discrete LTI
kernel (:mod:`throttlelab.controllers.lti`) is, unsaturated (``v = u``, its own use of its
output ``E v`` kept inside it)::

    xc+ = (A + E C) xc + (B + E D)[:, 1:] y,    u = C xc + D[1:] y,    y = [angle, current]

and the plant is the zero-order-hold 3rd-order throttle (states ``[i, w, th]``, input ``v``).
Between controller and plant a gain ``k`` and ``d`` samples of delay are inserted,
``v[n] = k u[n - d]``. With the open-loop states ``x = [xp; xc]``, ``x+ = A0 x + b v`` and
``u = c x``, the loop transfer (python-control's negative-feedback convention) is
``L(z) = -c (zI - A0)^-1 b`` and the closed loop ``A0 + k b c``: rank one in ``k``.

Every margin is established on that closed loop, not read off a frequency plot:

* **gain margins** ``gain_margin_dB`` (``k > 1``) and ``gain_margin_low_dB`` (``k < 1``): the
  first gain, going up from (down from) the nominal ``k = 1``, at which the spectral radius
  of ``A0 + k b c`` reaches 1. It is found by scanning ``k`` over ``GAIN_RANGE`` (log-spaced,
  60 points per decade, plus the gains ``-1/L`` at every real crossing of the frequency
  response, so that a narrow unstable window cannot fall between points), then bisection to
  ``1e-9`` relative. The loop is checked stable just inside and unstable just outside
  (``k (1 -/+ 1e-6)``). ``+inf`` / ``-inf`` dB means no instability in the tested range
  ``1e-6 .. 1e6`` (-120 .. +120 dB), i.e. the margin lies beyond it (not proven unbounded);
  the frequency is that of the eigenvalue on the unit circle, ``|arg z| / h``.
* **phase margin**: ``|L| = 1`` crossings on a dense grid (4000 log- and 2000 linearly
  spaced frequencies up to ``pi / h``), refined by Brent's method; the smallest
  ``180 + arg L`` in (-180, 180]. Verified with a complex gain ``exp(-j phi)``: stable for
  every ``phi`` up to just below the margin (200 points), and an eigenvalue on the circle
  at ``exp(j w_gc h)`` at the margin. Without a gain crossover it is ``inf``.
* **delay margin** ``delay_margin_s``: the smallest ``(phase lag to -180 deg) / w_gc`` over
  the gain crossovers [s] (the extra continuous delay that makes the loop marginal);
  ``delay_margin_samples``: the largest whole number of extra samples ``d`` with the loop
  stable for every delay ``0 .. d`` and unstable with ``d + 1`` (``d`` shift states
  appended); the two agree, ``d h < delay_margin_s <= (d + 1) h``, for these loops.
* **modulus margin** ``min |1 + L|`` (``= 1 / max |S|``) on the grid, refined; verified by
  the complex gain ``-1/L(w)`` at its frequency putting an eigenvalue on the circle there,
  and by the bounds ``|1 - 1/k|`` of the gain margins.

A check that fails raises :class:`MarginCheckError`: a contradicted value is never reported.

Sliding-mode controllers have no loop transfer function: their margins are found by
simulation (:mod:`~throttlelab.robustness.smc_margins`, a bracketing bisection on the
simulated loop); :func:`margins_of` gives either kind, :func:`design_margins` the verified
linear ones only (``ValueError`` for sliding mode and the open loop).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import optimize

from .._validate import positive
from ..controllers.base import ControllerDesign
from ..controllers.common import zoh_model
from ..controllers.lti import KIND, lti_matrices
from ..params import ThrottleParams

__all__ = [
    "GAIN_RANGE",
    "LoopMargins",
    "MarginCheckError",
    "controller_matrices",
    "design_margins",
    "discrete_loop_margins",
    "margins_of",
]

#: Gains tested for the gain margins (factor on the voltage): -120 .. +120 dB.
GAIN_RANGE = (1e-6, 1e6)
_REL = 1e-9  # bisection tolerance on k (relative)
_SIDE = 1e-6  # "just inside / outside" a margin (relative)
# plant state [i, w, th] -> measured [angle, current]
_CY = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


class MarginCheckError(RuntimeError):
    """A margin that the closed-loop eigenvalue check contradicts (a bug, never a result)."""


@dataclass(frozen=True)
class LoopMargins:
    """Verified stability margins of one loop broken at the plant input (module docstring).

    Attributes
    ----------
    controller : str
        The controller ('' for a loop given as matrices).
    sample_time_s : float
        Sample time ``h`` [s].
    closed_loop_stable : bool
        Nominal closed loop stable (all eigenvalues inside the unit circle); if not, every
        margin is nan (an unstable loop has none).
    gain_margin_dB, gain_margin_low_dB : float
        Upper (``> 0``) and lower (``< 0``) gain margins on the voltage [dB]; ``inf`` /
        ``-inf``: no instability in ``gain_range_tested``.
    gain_margin_frequency_rad_s, gain_margin_low_frequency_rad_s : float
        Frequency of the eigenvalue on the unit circle at those gains [rad/s] (nan if none).
    phase_margin_deg : float
        Phase margin [deg] (``inf`` when ``|L|`` never crosses 1).
    phase_margin_frequency_rad_s : float
        Gain-crossover frequency of the phase margin [rad/s] (nan if none).
    delay_margin_s : float
        Extra loop delay that makes the loop marginal [s] (``inf`` without a gain crossover).
    delay_margin_frequency_rad_s : float
        The gain crossover that decides it [rad/s].
    delay_margin_samples : float
        Whole extra samples of delay the loop tolerates (stable with that many, unstable
        with one more); a whole number, ``inf`` without a gain crossover, nan when it would
        exceed ``max_delay_samples`` (not verified; ``delay_margin_s`` still given).
    modulus_margin : float
        ``min |1 + L|`` over ``0 < w <= pi / h`` (dimensionless).
    modulus_margin_frequency_rad_s : float
        Where the minimum lies [rad/s].
    gain_range_tested : tuple of float
        The factors on the voltage the gain-margin search covered.
    """

    controller: str
    sample_time_s: float
    closed_loop_stable: bool
    gain_margin_dB: float
    gain_margin_frequency_rad_s: float
    gain_margin_low_dB: float
    gain_margin_low_frequency_rad_s: float
    phase_margin_deg: float
    phase_margin_frequency_rad_s: float
    delay_margin_s: float
    delay_margin_frequency_rad_s: float
    delay_margin_samples: float
    modulus_margin: float
    modulus_margin_frequency_rad_s: float
    gain_range_tested: tuple[float, float] = GAIN_RANGE

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    @property
    def gain_margin(self) -> float:
        """Upper gain margin as a factor on the voltage."""
        return 10.0 ** (self.gain_margin_dB / 20.0)

    @property
    def gain_margin_low(self) -> float:
        """Lower gain margin as a factor on the voltage (0 for ``-inf`` dB)."""
        return 10.0 ** (self.gain_margin_low_dB / 20.0)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: inf and nan as ``None``, with ``*_beyond_range`` flags for the gains.

        The controller is under ``controller`` and, for files read by earlier code, under
        its old name ``controller_id`` too.
        """
        out: dict[str, object] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float):
                value = value if math.isfinite(value) else None
            out[key] = list(value) if isinstance(value, tuple) else value
            if key == "controller":  # and its old name, for readers of earlier files
                out["controller_id"] = value
        if self.closed_loop_stable and math.isfinite(self.delay_margin_samples):
            out["delay_margin_samples"] = int(self.delay_margin_samples)
        out["gain_margin_beyond_range"] = math.isinf(self.gain_margin_dB)
        out["gain_margin_low_beyond_range"] = math.isinf(self.gain_margin_low_dB)
        return out


def _rho(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m)))) if m.size else 0.0


def _response(a0, b, c, w, h) -> np.ndarray:
    """``L(e^(j w h)) = -c (zI - A0)^-1 b`` at the frequencies ``w`` [rad/s]."""
    z = np.exp(1j * np.asarray(w, float) * h)
    n = a0.shape[0]
    x = np.linalg.solve(z[:, None, None] * np.eye(n) - a0, np.broadcast_to(b, (z.size, n, 1)))
    return -(c @ x)[:, 0, 0]


def _grid(h: float) -> np.ndarray:
    wn = math.pi / h
    return np.unique(
        np.concatenate(
            [
                np.logspace(math.log10(1e-6 * wn), math.log10(wn), 4000),
                np.linspace(wn / 2000, wn, 2000),
            ]
        )
    )


def _sign_roots(f, w: np.ndarray, fw: np.ndarray) -> list[float]:
    """Roots of ``f`` between grid points where ``fw`` changes sign (Brent, 1e-13 relative)."""
    idx = np.nonzero(np.sign(fw[:-1]) * np.sign(fw[1:]) < 0)[0]
    return [optimize.brentq(f, w[i], w[i + 1], xtol=1e-13 * w[i], rtol=1e-14) for i in idx]


def _gain_margin(rho_k, candidates, up: bool, g_range) -> float:
    """First ``k`` from 1 upwards (``up``) or downwards where the spectral radius reaches 1."""
    end = g_range[1] if up else g_range[0]
    decades = abs(math.log10(end))
    pts = set(np.logspace(0.0, math.log10(end), int(60 * decades) + 1)[1:])
    for c in candidates:
        if (c > 1.0) == up and g_range[0] <= c <= g_range[1]:
            pts.update((c * (1 - _SIDE), c, c * (1 + _SIDE)))
    prev = 1.0
    for k in sorted(pts, reverse=not up):
        if rho_k(k) >= 1.0:
            lo, hi = prev, k  # lo stable, hi not
            while abs(hi / lo - 1.0) > _REL:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if rho_k(mid) < 1.0 else (lo, mid)
            return math.sqrt(lo * hi)
        prev = k
    return math.inf if up else 0.0


def discrete_loop_margins(
    ap,
    bp,
    cp,
    ak,
    bk,
    ck,
    dk,
    h: float,
    *,
    controller_id: str = "",
    gain_range: tuple[float, float] = GAIN_RANGE,
    max_delay_samples: int = 2000,
) -> LoopMargins:
    """Verified margins of a discrete loop given as state-space matrices.

    Plant ``xp+ = ap xp + bp v``, ``y = cp xp`` (strictly proper); controller
    ``xc+ = ak xc + bk y``, ``u = ck xc + dk y``; nominally ``v = u`` (positive feedback: the
    controller carries its own sign, e.g. ``dk = -Kp`` for a P loop).

    Parameters
    ----------
    ap, bp, cp : array_like
        Shapes (n, n), (n,) or (n, 1), (p, n): plant; ``bp`` in state units per volt.
    ak, bk, ck, dk : array_like
        Shapes (m, m), (m, p), (m,), (p,): controller (``m = 0`` for a static one).
    h : float
        Sample time [s].
    controller_id : str, keyword-only
        Name for the result.
    gain_range : (float, float), keyword-only
        Factors on the voltage searched for the gain margins (``lo < 1 < hi``).
    max_delay_samples : int, keyword-only
        Largest delay verified by eigenvalues [samples]; beyond it ``delay_margin_samples``
        is nan.

    Returns
    -------
    LoopMargins
    """
    ap = np.atleast_2d(np.asarray(ap, float))
    n = ap.shape[0]
    cp = np.asarray(cp, float).reshape(-1, n)
    ak = np.asarray(ak, float)
    m = 0 if ak.size == 0 else ak.shape[0]
    ak = ak.reshape(m, m)
    bk = np.asarray(bk, float).reshape(m, cp.shape[0])
    h = positive(h, "h")
    if not gain_range[0] < 1.0 < gain_range[1]:
        raise ValueError(f"gain_range: must satisfy lo < 1 < hi, got {gain_range!r}")
    a0 = np.block([[ap, np.zeros((n, m))], [bk @ cp, ak]])
    b = np.vstack([np.asarray(bp, float).reshape(n, 1), np.zeros((m, 1))])
    c = np.hstack([np.asarray(dk, float).reshape(1, -1) @ cp, np.asarray(ck, float).reshape(1, m)])
    bc = b @ c
    nan = math.nan
    tested = (gain_range[0], gain_range[1])
    if _rho(a0 + bc) >= 1.0:
        return LoopMargins(
            controller_id,
            float(h),
            False,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            tested,
        )

    def rho_k(k: float) -> float:
        return _rho(a0 + k * bc)

    def unit_eig_frequency(g: complex) -> float:
        lam = np.linalg.eigvals(a0 + g * bc)
        return abs(float(np.angle(lam[np.argmax(np.abs(lam))]))) / h

    # real crossings of L on the grid (and at w = pi/h, w = 0): candidate gains k = -1/L
    w = _grid(h)
    lw = _response(a0, b, c, w, h)
    cands = [
        -1.0 / _response(a0, b, c, [x], h)[0].real
        for x in _sign_roots(lambda x: _response(a0, b, c, [x], h)[0].imag, w, lw.imag)
    ]
    cands.append(-1.0 / lw[-1].real)
    if np.min(np.abs(np.linalg.eigvals(a0) - 1.0)) > 1e-9:
        cands.append(-1.0 / _response(a0, b, c, [0.0], h)[0].real)
    cands = [k for k in cands if k > 0 and math.isfinite(k)]
    k_up = _gain_margin(rho_k, cands, True, gain_range)
    k_lo = _gain_margin(rho_k, cands, False, gain_range)
    for k in (k_up, k_lo):
        inside, outside = (
            (k * (1 - _SIDE), k * (1 + _SIDE)) if k > 1 else (k * (1 + _SIDE), k * (1 - _SIDE))
        )
        if 0 < k < math.inf and not rho_k(inside) < 1.0 <= rho_k(outside):
            raise MarginCheckError(f"{controller_id}: gain margin k = {k:.9g} not bracketed")
    w_up = unit_eig_frequency(k_up) if math.isfinite(k_up) else nan
    w_lo = unit_eig_frequency(k_lo) if k_lo > 0 else nan

    # gain crossovers |L| = 1: phase margin and delay margin
    def log_mag(x: float) -> float:
        return math.log(abs(_response(a0, b, c, [x], h)[0]))

    wgc = _sign_roots(log_mag, w, np.log(np.abs(lw)))
    pm, w_pm, tau, w_tau = math.inf, nan, math.inf, nan
    for x in wgc:
        lag = 180.0 + math.degrees(float(np.angle(_response(a0, b, c, [x], h)[0])))
        signed = (lag + 180.0) % 360.0 - 180.0  # in [-180, 180)
        if abs(signed) < abs(pm):
            pm, w_pm = signed, x
        if math.radians(lag % 360.0) / x < tau:
            tau, w_tau = math.radians(lag % 360.0) / x, x
    if math.isfinite(pm):
        _check_phase_margin(a0, bc, pm, w_pm, h, controller_id)

    # whole-sample delay margin: append d shift states v[n] = u[n - d]
    if math.isfinite(tau):
        samples = float(_delay_samples(a0, b, c, tau, h, max_delay_samples))
    else:
        samples = math.inf

    # modulus margin min |1 + L|
    mag = np.abs(1.0 + lw)
    i = int(np.argmin(mag))
    sm, w_sm = float(mag[i]), float(w[i])
    lo_w, hi_w = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if hi_w > lo_w:
        res = optimize.minimize_scalar(
            lambda x: abs(1.0 + _response(a0, b, c, [x], h)[0]),
            bounds=(lo_w, hi_w),
            method="bounded",
            options={"xatol": 1e-10 * hi_w},
        )
        if res.fun < sm:
            sm, w_sm = float(res.fun), float(res.x)
    _check_modulus(a0, b, c, bc, sm, w_sm, k_up, k_lo, h, controller_id)
    return LoopMargins(
        controller_id,
        float(h),
        True,
        20.0 * math.log10(k_up),
        w_up,
        20.0 * math.log10(k_lo) if k_lo > 0 else -math.inf,
        w_lo,
        pm,
        w_pm,
        tau,
        w_tau,
        samples,
        sm,
        w_sm,
        tested,
    )


def _delay_samples(a0, b, c, tau: float, h: float, max_d: int) -> float:
    """Whole extra samples ``d`` of delay the loop tolerates, verified by eigenvalues.

    The Nyquist curve of ``L(z) z^-d`` passes through -1 only at delays of a gain crossover's
    phase condition, the smallest of which is ``tau``: so the loop is stable for every
    ``d h < tau``, and the candidate is ``d = ceil(tau / h) - 1``. It is accepted when the
    loop with ``d`` extra samples is stable and with ``d + 1`` unstable (two eigenvalue
    problems instead of ``d``); otherwise the delays ``1, 2, ...`` are tried one by one.
    nan when ``tau`` exceeds ``max_d`` samples (a slow loop: the check would take minutes).
    """
    if math.ceil(tau / h) > max_d:
        return math.nan  # too long to verify by eigenvalues; delay_margin_s still stands
    d = max(0, math.ceil(tau / h) - 1)
    if (d == 0 or _rho(_delayed(a0, b, c, d)) < 1.0) and _rho(_delayed(a0, b, c, d + 1)) >= 1.0:
        return d
    d = 0
    while _rho(_delayed(a0, b, c, d + 1)) < 1.0:
        d += 1
        if d + 1 > max_d:
            return math.nan
    return d


def _delayed(a0, b, c, d: int) -> np.ndarray:
    """Closed loop with ``d >= 1`` samples of delay: states ``[x; u[n-1] ... u[n-d]]``."""
    n = a0.shape[0]
    big = np.zeros((n + d, n + d))
    big[:n, :n] = a0
    big[:n, n + d - 1] = b[:, 0]
    big[n, :n] = c[0]
    for j in range(1, d):
        big[n + j, n + j - 1] = 1.0
    return big


def _check_phase_margin(a0, bc, pm: float, w_pm: float, h: float, cid: str) -> None:
    """Complex gain ``exp(-j phi)``: stable for ``phi`` short of ``pm``, marginal at it."""
    for phi in np.linspace(0.0, math.radians(pm) * (1 - _SIDE), 200):
        if _rho(a0 + np.exp(-1j * phi) * bc) >= 1.0:
            raise MarginCheckError(f"{cid}: unstable at {math.degrees(phi):.6g} deg phase lag")
    lam = np.linalg.eigvals(a0 + np.exp(-1j * math.radians(pm)) * bc)
    if np.min(np.abs(lam - np.exp(1j * w_pm * h))) > 1e-6:
        raise MarginCheckError(f"{cid}: no eigenvalue at the gain crossover {w_pm:.9g} rad/s")


def _check_modulus(a0, b, c, bc, sm, w_sm, k_up, k_lo, h, cid) -> None:
    """The gain ``-1/L(w_sm)`` puts an eigenvalue at ``w_sm``; ``sm`` within the gain bounds."""
    g = -1.0 / _response(a0, b, c, [w_sm], h)[0]
    lam = np.linalg.eigvals(a0 + g * bc)
    bounds = [1.0 - 1.0 / k_up] + ([1.0 / k_lo - 1.0] if k_lo > 0 else [])
    if np.min(np.abs(lam - np.exp(1j * w_sm * h))) > 1e-6 or sm > min(bounds) + 1e-9:
        raise MarginCheckError(f"{cid}: modulus margin {sm:.9g} contradicts the closed loop")


def controller_matrices(
    design: ControllerDesign,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Effective controller from ``[angle, current]`` to ``u`` (unsaturated, ``v = u``).

    Returns ``(Ak, Bk, Ck, Dk)`` with shapes (m, m), (m, 2), (1, m), (1, 2): ``A + E C``,
    ``(B + E D)[:, 1:]``, ``C``, ``D[1:]`` of the LTI kernel (demand and ``u0`` left out).
    """
    mats = lti_matrices(design)
    n = mats["A"].shape[0]
    ak = mats["A"] + np.outer(mats["E"], mats["C"])
    bk = (mats["B"] + np.outer(mats["E"], mats["D"]))[:, 1:]
    return ak, bk.reshape(n, 2), mats["C"].reshape(1, n), mats["D"][1:].reshape(1, 2)


def design_margins(design: ControllerDesign, params: ThrottleParams) -> LoopMargins:
    """Verified margins of a designed LTI-kernel controller on the ZOH linear plant.

    Parameters
    ----------
    design : ControllerDesign
        An LTI-kernel design; sliding-mode (simulated margins: :func:`margins_of`) and
        open-loop designs raise ``ValueError``.
    params : ThrottleParams
        The plant (3rd-order linear model, ZOH at the controller sample time).

    Returns
    -------
    LoopMargins
    """
    if not isinstance(design, ControllerDesign):
        raise ValueError(f"design: expected a ControllerDesign, got {type(design).__name__}")
    if not isinstance(params, ThrottleParams):
        raise ValueError(f"params: expected ThrottleParams, got {type(params).__name__}")
    if design.kind != KIND:
        if design.kind == 3:
            raise ValueError(
                f"margins: {design.id} has no loop transfer function; its margins "
                "are simulated (margins_of, robustness.smc_margins)"
            )
        raise ValueError(
            f"margins: {design.id} (kernel kind {design.kind}) has no feedback "
            "loop to take margins of"
        )
    h = design.spec.sample_time_s
    ad, bv, _ = zoh_model(params, h)
    return discrete_loop_margins(
        ad, bv, _CY, *controller_matrices(design), h, controller_id=design.id
    )


def margins_of(design: ControllerDesign, params: ThrottleParams, *, seed: int = 0):
    """The margins of any closed-loop design: verified linear ones, or simulated ones.

    LTI-kernel designs get :func:`design_margins` (a :class:`LoopMargins`); sliding-mode
    designs (kernel kind 3) get :func:`~throttlelab.robustness.smc_margins.simulated_margins`
    (a ``SimulatedMargins``, its nonlinear runs with sensor-noise seed ``seed``); the open
    loop raises ``ValueError``.
    """
    if isinstance(design, ControllerDesign) and design.kind == 3:
        if not isinstance(params, ThrottleParams):
            raise ValueError(f"params: expected ThrottleParams, got {type(params).__name__}")
        from .smc_margins import simulated_margins

        return simulated_margins(design, params, seed=seed)
    return design_margins(design, params)
