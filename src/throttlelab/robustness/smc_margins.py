"""Margins of the sliding-mode loops, by simulation (no loop transfer function exists).

The sliding-mode controllers (kernel kind 3) are nonlinear, so their margins are found on
the simulated loop itself, with the gain ``k`` and the extra delay ``d`` that the simulator
inserts between controller and plant for every controller (:class:`~throttlelab.simulator.
SimOptions` ``loop_gain``, ``loop_delay_samples``: ``v_plant[n] = k sat(v[n - d])``).

Settling criterion (:data:`SETTLE_WINDOW_S`, :data:`LIMIT_CYCLE_PP_RAD`): a step of
``STEP_RAD`` at ``STEP_TIME_S`` is run for ``DURATION_S``; the loop **settles** when, over
the last ``SETTLE_WINDOW_S`` of the run, every angle is finite, the error ``|th - ref|``
stays inside the 5 % band of the step, the angle's peak-to-peak excursion exceeds the
one of the nominal run (``k = 1``, ``d = 0``) by at most ``LIMIT_CYCLE_PP_RAD`` (2 mrad),
and the controller's voltage stays off its limit ``+/- v_max`` (unless the nominal run's
touches it there too). A loop that diverges (or sits at a hard stop) leaves the band; one
that limit-cycles above 2 mrad peak-to-peak beyond its nominal chatter fails the second
test; a divergence that the voltage limit holds to a fast oscillation the plate hardly
shows (``lsf-i`` beyond its margin: a 500 Hz mode at ``z = -1``) fails the third; one too
sluggish to reach the band within the run fails too (the margin is then the run's, stated
as such: the lower gain margins on the linear plant are of this kind).

* **gain margins**, on the linear plant (no supply limit, ideal sensor, step 0 -> 0.1 rad)
  and on the nonlinear plant (the gain after the supply limit, ADC sensor, step
  0.6 -> 0.7 rad): from ``k = 1`` upwards (downwards) in steps of ``2^(1/4)`` to the first
  ``k`` that does not settle, then bisection in ``log k`` to ``GAIN_REL`` between the last
  settling and the first failing gain. The margin is the settling end of that bracket; both
  ends are in the result (``*_bracket``). None in ``GAIN_RANGE``: ``+/-inf`` dB (beyond).
* **delay margin**: the largest ``d`` with every delay ``0 .. d`` settling and ``d + 1`` not
  (a scan, ``d = 1, 2, ...``), on both plants; ``delay_margin_s = d h``.
* **phase and modulus margins** (linear plant): a sine of ``INJECTION_V`` is added at the
  plant input (``SimOptions.injection_V``); over whole periods of the steady response the
  fundamentals of the controller output ``U`` and of the plant input ``V = U + injection``
  give the loop transfer in the describing-function sense, ``L = -U / V`` (for a linear
  loop exactly ``L(e^(jwh))``). The gain crossover ``|L| = 1`` is bracketed on a log grid
  and refined by bisection; ``phase_margin_deg = 180 + arg L`` there, the modulus margin
  ``min |1 + L|`` over the grid. These depend on the injected amplitude for a nonlinear loop.
* **disturbance sensitivity** (linear plant, holding ``STEP_RAD``): torque sines of
  ``DISTURBANCE_NM`` at the plate over ``FREQUENCIES_RAD_S``; per frequency the peak of the
  angle's deviation from the undisturbed run over whole periods, per N m; its maximum over
  the sweep is ``disturbance_peak_rad_per_Nm`` (compare
  :func:`~throttlelab.robustness.frequency.assess_frequency` for the linear loops).

Seeds: the nonlinear runs use the sensor-noise seed ``seed`` (in the result).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ..scenarios import Scenario
from ..simulator import SimOptions, simulate

__all__ = [
    "LIMIT_CYCLE_PP_RAD",
    "SimulatedMargins",
    "loop_scenario",
    "settles",
    "simulated_margins",
]

#: Extra peak-to-peak limit cycle over the nominal one that counts as not settled [rad].
LIMIT_CYCLE_PP_RAD = 2e-3
STEP_RAD = 0.1  # step size [rad]
STEP_TIME_S = 0.5
DURATION_S = 3.0
SETTLE_WINDOW_S = 1.0
BAND = 0.05  # settling band, fraction of the step
GAIN_RANGE = (1e-2, 1e2)  # factors on the voltage searched (-40 .. +40 dB)
GAIN_REL = 1e-3  # bisection tolerance on k (relative)
MAX_DELAY = 200  # samples
INJECTION_V = 0.5
DISTURBANCE_NM = 0.05
FREQUENCIES_RAD_S = tuple(float(w) for w in np.logspace(0.0, math.log10(2500.0), 25))
#: initial angle of the step on each plant [rad]
START_RAD = {"linear": 0.0, "nonlinear": 0.6}


@dataclass(frozen=True)
class SimulatedMargins:
    """Margins of a loop found by simulation (module docstring: criterion and method).

    Attributes
    ----------
    controller : str
        The controller id.
    sample_time_s : float
        Controller sample time ``h`` [s].
    gain_margin_dB, gain_margin_low_dB : float
        Upper / lower gain margin on the linear plant [dB] (``+/-inf``: none in the range).
    gain_margin_nonlinear_dB, gain_margin_low_nonlinear_dB : float
        The same on the nonlinear plant, the gain after the supply limit [dB].
    gain_brackets : dict
        ``name -> (settling k, failing k)`` of each gain margin (factors on the voltage).
    delay_margin_samples, delay_margin_nonlinear_samples : int
        Largest extra delay [samples] with the loop settling for every delay up to it.
    delay_margin_s, delay_margin_nonlinear_s : float
        The same in seconds, ``d h``.
    phase_margin_deg : float
        ``180 + arg L`` at the measured gain crossover (linear plant, injected sine) [deg].
    phase_margin_frequency_rad_s : float
        The gain crossover ``|L| = 1`` [rad/s].
    modulus_margin : float
        ``min |1 + L|`` over the injection frequencies (dimensionless).
    modulus_margin_frequency_rad_s : float
    disturbance_peak_rad_per_Nm : float
        Largest peak angle deviation per N m of torque sine over the sweep [rad/(N m)].
    disturbance_peak_frequency_rad_s : float
    frequencies_rad_s, loop_response, disturbance_magnitude : tuple
        The sweep: frequencies [rad/s], measured ``L`` (complex), peak deviation per N m.
    nominal_pp_rad : dict
        Peak-to-peak angle over the settle window of the nominal run, per plant [rad].
    seed : int
        Sensor-noise seed of the nonlinear runs.
    """

    controller: str
    sample_time_s: float
    gain_margin_dB: float
    gain_margin_low_dB: float
    gain_margin_nonlinear_dB: float
    gain_margin_low_nonlinear_dB: float
    delay_margin_samples: int
    delay_margin_nonlinear_samples: int
    delay_margin_s: float
    delay_margin_nonlinear_s: float
    phase_margin_deg: float
    phase_margin_frequency_rad_s: float
    modulus_margin: float
    modulus_margin_frequency_rad_s: float
    disturbance_peak_rad_per_Nm: float
    disturbance_peak_frequency_rad_s: float
    gain_brackets: dict[str, tuple[float, float]] = field(repr=False)
    nominal_pp_rad: dict[str, float] = field(repr=False)
    frequencies_rad_s: tuple[float, ...] = field(repr=False)
    loop_response: tuple[complex, ...] = field(repr=False)
    disturbance_magnitude: tuple[float, ...] = field(repr=False)
    seed: int = 0
    method: str = "simulated"

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: inf and nan as ``None``; ``L`` as ``[re, im]`` pairs; the criterion.

        The controller is under ``controller`` and, for files read by earlier code, under
        its old name ``controller_id`` too.
        """
        out: dict[str, object] = {}
        for key, value in asdict(self).items():
            if key == "loop_response":
                value = [[v.real, v.imag] for v in value]
            elif isinstance(value, float):
                value = value if math.isfinite(value) else None
            elif isinstance(value, tuple):
                value = list(value)
            out[key] = value
            if key == "controller":  # and its old name, for readers of earlier files
                out["controller_id"] = value
        for key in (
            "gain_margin_dB",
            "gain_margin_low_dB",
            "gain_margin_nonlinear_dB",
            "gain_margin_low_nonlinear_dB",
        ):
            out[key.replace("_dB", "_beyond_range")] = math.isinf(getattr(self, key))
        out["criterion"] = {
            "step_rad": STEP_RAD,
            "duration_s": DURATION_S,
            "settle_window_s": SETTLE_WINDOW_S,
            "band_fraction": BAND,
            "limit_cycle_pp_rad": LIMIT_CYCLE_PP_RAD,
            "gain_range_tested": list(GAIN_RANGE),
            "injection_V": INJECTION_V,
            "disturbance_Nm": DISTURBANCE_NM,
        }
        return out


def loop_scenario(h: float, plant: str) -> Scenario:
    """The step of the settling criterion on ``plant`` (``linear`` or ``nonlinear``)."""
    n = int(round(DURATION_S / h))
    t = np.arange(n) * h
    start = START_RAD[plant]
    ref = np.where(t >= STEP_TIME_S - 1e-12, start + STEP_RAD, start)
    return Scenario(
        f"margin-step-{plant}",
        h,
        ref,
        np.zeros(n),
        STEP_TIME_S,
        start,
        start + STEP_RAD,
        initial_angle=start,
    )


def _window(run) -> tuple[np.ndarray, np.ndarray]:
    keep = run.time_s >= run.time_s[-1] - SETTLE_WINDOW_S
    return run.angle_rad[keep], run.ref_rad[keep]


def _peak_voltage(run) -> float:
    keep = run.time_s >= run.time_s[-1] - SETTLE_WINDOW_S
    return float(np.max(np.abs(run.voltage_V[keep])))


def settles(run, nominal_pp_rad: float, v_limit_V: float = math.inf) -> bool:
    """The settling criterion (module docstring) for a run of :func:`loop_scenario`.

    ``v_limit_V``: the controller's voltage limit (``inf``: not checked, e.g. when the
    nominal run touches it in the window); the run needs ``voltage_V`` recorded then.
    """
    th, ref = _window(run)
    if not np.all(np.isfinite(th)):
        return False
    if np.max(np.abs(th - ref)) > BAND * STEP_RAD:
        return False
    if math.isfinite(v_limit_V) and _peak_voltage(run) >= v_limit_V * (1.0 - 1e-9):
        return False
    return float(np.ptp(th)) <= nominal_pp_rad + LIMIT_CYCLE_PP_RAD


def _options(plant: str, **kw) -> SimOptions:
    return SimOptions(plant=plant, signals=("angle_rad", "voltage_V"), **kw)


def _setting(ok: Callable[..., bool], option: str) -> Callable[[float], bool]:
    """``ok`` as a function of one :class:`SimOptions` field ``option``."""
    return lambda value: ok(**{option: value})


def _gain_margin(ok: Callable[[float], bool], up: bool) -> tuple[float, tuple[float, float]]:
    """First failing gain from 1 up (down) in 2^(1/4) steps, bisected; (margin, bracket)."""
    step = 2.0 ** (0.25 if up else -0.25)
    end = GAIN_RANGE[1] if up else GAIN_RANGE[0]
    good, k = 1.0, step
    while (k <= end) if up else (k >= end):
        if not ok(k):
            bad = k
            while abs(bad / good - 1.0) > GAIN_REL:
                mid = math.sqrt(good * bad)
                good, bad = (mid, bad) if ok(mid) else (good, mid)
            return good, (good, bad)
        good, k = k, k * step
    return (math.inf if up else 0.0), (good, math.nan)


def _delay_margin(ok: Callable[[int], bool]) -> int:
    for d in range(1, MAX_DELAY + 1):
        if not ok(d):
            return d - 1
    raise ValueError(f"max delay: still settling with {MAX_DELAY} samples of delay")


def _fundamental(t: np.ndarray, x: np.ndarray, w: float) -> complex:
    """Least-squares complex amplitude ``X`` of ``x ~ Re(X e^(j w t)) + const``."""
    a = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    coef = np.linalg.lstsq(a, x, rcond=None)[0]
    return complex(coef[0], coef[1])


def _sweep_window(w: float, h: float) -> tuple[int, int]:
    """Samples of (transient, measurement over whole periods) at ``w`` [rad/s]."""
    period = 2.0 * math.pi / w
    cycles = max(4, math.ceil(0.5 / period))
    return int(round(max(0.5, 3 * period) / h)), int(round(cycles * period / h))


def _loop_response(design, params, w: float) -> complex:
    h = design.spec.sample_time_s
    n0, n1 = _sweep_window(w, h)
    ref = np.full(n0 + n1, STEP_RAD)
    sc = Scenario("injection", h, ref, np.zeros_like(ref), initial_angle=STEP_RAD)
    opts = SimOptions(
        plant="linear", signals=("voltage_V",), injection_V=INJECTION_V, injection_rad_s=w
    )
    run = simulate(design, params, sc, options=opts)
    t = run.time_s[n0:]
    u = _fundamental(t, run.signal("voltage_V")[n0:], w)
    inj = _fundamental(t, INJECTION_V * np.sin(w * t), w)
    return -u / (u + inj)


def _disturbance_peak(design, params, w: float, base_cache: dict) -> float:
    h = design.spec.sample_time_s
    n0, n1 = _sweep_window(w, h)
    n = n0 + n1
    ref = np.full(n, STEP_RAD)
    t = np.arange(n) * h
    opts = SimOptions(plant="linear", signals=("angle_rad",))
    if n not in base_cache:
        sc0 = Scenario("hold", h, ref, np.zeros(n), initial_angle=STEP_RAD)
        base_cache[n] = simulate(design, params, sc0, options=opts).angle_rad
    sc = Scenario("torque-sine", h, ref, DISTURBANCE_NM * np.sin(w * t), initial_angle=STEP_RAD)
    dev = simulate(design, params, sc, options=opts).angle_rad - base_cache[n]
    return float(np.max(np.abs(dev[n0:]))) / DISTURBANCE_NM


def _crossover(design, params, ws, lw) -> tuple[float, complex]:
    """First ``|L| = 1`` crossing on the grid, refined by bisection in log w (1e-4)."""
    mag = np.abs(lw)
    idx = np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)[0]
    if idx.size == 0:
        return math.nan, complex(math.nan)
    lo, hi = ws[idx[0]], ws[idx[0] + 1]
    sign_lo = mag[idx[0]] > 1.0
    l_mid = lw[idx[0]]
    while hi / lo - 1.0 > 1e-4:
        mid = math.sqrt(lo * hi)
        l_mid = _loop_response(design, params, mid)
        lo, hi = (mid, hi) if (abs(l_mid) > 1.0) == sign_lo else (lo, mid)
    return math.sqrt(lo * hi), l_mid


def simulated_margins(
    design: ControllerDesign, params: ThrottleParams, *, seed: int = 0
) -> SimulatedMargins:
    """Margins of any designed loop by simulation (module docstring); the sliding-mode case.

    Parameters
    ----------
    design : ControllerDesign
        A closed-loop design (used for the sliding-mode ids; on an LTI design the same
        numbers approximate the verified ones of :mod:`.margins`).
    params : ThrottleParams
        The plant.
    seed : int, keyword-only
        Sensor-noise seed of the nonlinear runs.

    Returns
    -------
    SimulatedMargins
    """
    if not isinstance(design, ControllerDesign):
        raise ValueError(f"design: expected a ControllerDesign, got {type(design).__name__}")
    if not isinstance(params, ThrottleParams):
        raise ValueError(f"params: expected ThrottleParams, got {type(params).__name__}")
    h = design.spec.sample_time_s
    db = {}
    delays, brackets, pp = {}, {}, {}
    for plant in ("linear", "nonlinear"):
        sc = loop_scenario(h, plant)
        nominal = simulate(design, params, sc, options=_options(plant), seed=seed)
        th, ref = _window(nominal)
        if not (np.all(np.isfinite(th)) and np.max(np.abs(th - ref)) <= BAND * STEP_RAD):
            raise ValueError(
                f"margins: {design.id} does not settle nominally on the {plant} "
                "plant; no margins to take"
            )
        pp[plant] = float(np.ptp(th))
        v_lim = params.v_max
        if _peak_voltage(nominal) >= v_lim * (1.0 - 1e-9):
            v_lim = math.inf

        def ok(plant: str = plant, sc: Scenario = sc, v_lim: float = v_lim, **kw: Any) -> bool:
            run = simulate(design, params, sc, options=_options(plant, **kw), seed=seed)
            return settles(run, pp[plant], v_lim)

        suffix = "" if plant == "linear" else "_nonlinear"
        k_up, b_up = _gain_margin(_setting(ok, "loop_gain"), True)
        k_lo, b_lo = _gain_margin(_setting(ok, "loop_gain"), False)
        db[f"gain_margin{suffix}_dB"] = 20.0 * math.log10(k_up)
        db[f"gain_margin_low{suffix}_dB"] = 20.0 * math.log10(k_lo) if k_lo > 0 else -math.inf
        brackets[f"gain_margin{suffix}"] = b_up
        brackets[f"gain_margin_low{suffix}"] = b_lo
        delays[plant] = _delay_margin(_setting(ok, "loop_delay_samples"))

    ws = np.array(FREQUENCIES_RAD_S)
    lw = np.array([_loop_response(design, params, w) for w in ws])
    w_gc, l_gc = _crossover(design, params, ws, lw)
    pm = (180.0 + math.degrees(float(np.angle(l_gc)))) if math.isfinite(w_gc) else math.inf
    pm = (pm + 180.0) % 360.0 - 180.0 if math.isfinite(pm) else pm
    sm = np.abs(1.0 + lw)
    i_sm = int(np.argmin(sm))
    cache: dict = {}
    dist = np.array([_disturbance_peak(design, params, w, cache) for w in ws])
    i_d = int(np.argmax(dist))
    return SimulatedMargins(
        controller=design.id,
        sample_time_s=float(h),
        gain_margin_dB=db["gain_margin_dB"],
        gain_margin_low_dB=db["gain_margin_low_dB"],
        gain_margin_nonlinear_dB=db["gain_margin_nonlinear_dB"],
        gain_margin_low_nonlinear_dB=db["gain_margin_low_nonlinear_dB"],
        delay_margin_samples=delays["linear"],
        delay_margin_nonlinear_samples=delays["nonlinear"],
        delay_margin_s=delays["linear"] * h,
        delay_margin_nonlinear_s=delays["nonlinear"] * h,
        phase_margin_deg=pm,
        phase_margin_frequency_rad_s=w_gc,
        modulus_margin=float(sm[i_sm]),
        modulus_margin_frequency_rad_s=float(ws[i_sm]),
        disturbance_peak_rad_per_Nm=float(dist[i_d]),
        disturbance_peak_frequency_rad_s=float(ws[i_d]),
        gain_brackets=brackets,
        nominal_pp_rad=pp,
        frequencies_rad_s=tuple(ws.tolist()),
        loop_response=tuple(complex(v) for v in lw),
        disturbance_magnitude=tuple(dist.tolist()),
        seed=int(seed),
    )
