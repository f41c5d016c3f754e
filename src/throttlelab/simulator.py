"""Sampled-data closed-loop simulation: compiled, single run or a batch of N plants.

The controller runs once per sample ``h`` (1 ms default) and its voltage is held (zero-order
hold) while the plant is integrated in ``substeps`` fixed sub-steps of ``h / substeps``
(:func:`throttlelab.plant.plant_substep`). A batch runs N plants, one parameter row each
(the Monte Carlo case), in parallel over the CPU cores; each row runs exactly the code of a
single run, so row k of a batch equals the single run of plant k.

Per sample the loop is: read the sensor (potentiometer, ADC, noise, wire-break check),
call the controller (``step``), hold its voltage over the sub-steps. A detected wire
break latches the safe output 0 V (the spring opens the valve).

Loop gain and delay (:attr:`SimOptions.loop_gain`, :attr:`SimOptions.loop_delay_samples`,
for margins by simulation, every controller alike): between the controller and the plant
the voltage is delayed by ``d`` whole samples and scaled by ``k``, ``v_plant[n] =
k sat(v[n - d])`` (``v[n] = 0`` before the run), with the supply limit ``sat`` of the
nonlinear plant *before* the gain (the plant's limit becomes ``k v_max``); the linear plant
has no limit. An injected sine ``a sin(w t_n)`` (:attr:`SimOptions.injection_V`,
:attr:`SimOptions.injection_rad_s`, held over the sample like the controller's voltage) is
added at the plant input, ``v_plant[n] = k sat(v[n - d]) + a sin(w t_n)`` (on the nonlinear
plant the sum is limited to ``+/- k v_max``): with it the loop transfer of any controller,
linear or not, is measured as ``L = -V/(V_plant)`` at the injected frequency. The recorded
``voltage_V`` stays the controller's output ``v[n]``. The defaults ``k = 1``, ``d = 0``,
``a = 0`` give the plain loop, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from . import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from ._validate import count, non_negative, positive
from .controllers.base import ControllerDesign
from .controllers.kernels import controller_init, controller_step
from .params import ThrottleParams
from .plant import (
    N_CONST,
    N_SENSOR,
    PLANT_FIELDS,
    advance_lanes,
    fill_sensor_constants,
    fill_substep_constants,
    gauss_pair,
    max_stable_substep,
    plant_vector,
    sensor_fast,
)
from .plant.sensor import S_INOISE, S_NOISE
from .plant.substep import C_VMAX
from .plant.vector import FRIC, NOISE, NONLIN, WS
from .results import BatchResult, SimResult
from .scenarios import Scenario

#: Signals a run can record, in the order of the kernel's output arrays.
SIGNALS = ("angle_rad", "speed_rad_s", "current_A", "voltage_V", "measured_angle_rad", "fault")

#: Bit of each signal in the kernel's recording mask (:func:`_mask`).
(REC_ANGLE, REC_SPEED, REC_CURRENT, REC_VOLTAGE, REC_MEASURED, REC_FAULT) = (
    1 << k for k in range(len(SIGNALS))
)

__all__ = ["SIGNALS", "SimOptions", "SimulationError", "simulate", "simulate_batch", "iter_batch"]


class SimulationError(ValueError):
    """Invalid simulation set-up (options, plant matrix, sub-step too coarse)."""


@dataclass(frozen=True, kw_only=True)
class SimOptions:
    """How to simulate.

    Attributes
    ----------
    plant : {"nonlinear", "linear"}
        ``linear`` drops friction, hard stops, pre-load and the supply limit.
    substeps : int
        Plant sub-steps per controller sample.
    sensor : {"adc", "ideal"} or None
        ``adc``: potentiometer, ADC quantisation, noise and wire-break detection; ``ideal``:
        the controller sees the true angle and current. ``None``: ``adc`` on the nonlinear
        plant, ``ideal`` on the linear one.
    friction : str or None
        Override the parameter set's friction model (``stick-slip``, ``karnopp``, ``lugre``,
        ``none``).
    record_every : int
        Keep every n-th sample in the result.
    signals : tuple of str
        Which signals to record (:data:`SIGNALS`); the others are ``None`` in the result.
        Recording fewer signals saves memory and time in large batches.
    loop_gain : float
        Factor ``k > 0`` on the voltage between controller and plant, after the nonlinear
        plant's supply limit (module docstring); 1.0: none.
    loop_delay_samples : int
        Extra whole samples ``d >= 0`` of delay between controller and plant; 0: none.
    injection_V, injection_rad_s : float
        Amplitude [V] (>= 0) and frequency [rad/s] (>= 0) of a sine added at the plant
        input (module docstring); amplitude 0: none.
    """

    plant: str = "nonlinear"
    substeps: int = 10
    sensor: str | None = None
    friction: str | None = None
    record_every: int = 1
    signals: tuple[str, ...] = ()
    loop_gain: float = 1.0
    loop_delay_samples: int = 0
    injection_V: float = 0.0
    injection_rad_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.signals:
            object.__setattr__(self, "signals", SIGNALS)
        unknown = [sig for sig in self.signals if sig not in SIGNALS]
        if unknown:
            raise SimulationError(f"signals: unknown {unknown}; choose from {list(SIGNALS)}")
        if self.plant not in ("nonlinear", "linear"):
            raise SimulationError(f"plant: must be 'nonlinear' or 'linear', got {self.plant!r}")
        if self.sensor not in (None, "adc", "ideal"):
            raise SimulationError(f"sensor: must be 'adc' or 'ideal', got {self.sensor!r}")
        for name in ("substeps", "record_every"):
            value = count(getattr(self, name), name, minimum=1, error=SimulationError)
            object.__setattr__(self, name, value)
        d = count(self.loop_delay_samples, "loop_delay_samples", error=SimulationError)
        object.__setattr__(self, "loop_delay_samples", d)
        k = positive(self.loop_gain, "loop_gain", error=SimulationError)
        object.__setattr__(self, "loop_gain", k)
        for name in ("injection_V", "injection_rad_s"):
            amount = non_negative(getattr(self, name), name, error=SimulationError)
            object.__setattr__(self, name, amount)

    @property
    def ideal_sensor(self) -> bool:
        """Whether the controller sees the true angle and current."""
        return self.sensor == "ideal" or (self.sensor is None and self.plant == "linear")


#: Plants advanced together by one compiled loop: their independent update chains overlap
#: in the CPU pipeline (each lane's arithmetic is exactly that of a single run).
LANES = 8


@njit(cache=True, inline="always")
def _run_group(
    P,
    kind,
    C,
    nx,
    ref,
    torque,
    seeds,
    dt,
    substeps,
    rec,
    mask,
    k_spring,
    k_wire,
    ideal,
    th0,
    gain,
    delay,
    inj_a,
    inj_w,
    o_th,
    o_w,
    o_i,
    o_v,
    o_y,
    o_f,
):
    """Simulate the plants of the rows of ``P`` (a few lanes) side by side."""
    # Thread-local tables: row views of arrays shared between threads would bounce their
    # reference counts between cores at every sample.
    n_lanes = P.shape[0]
    shared = C.shape[0] == 1
    C = C.copy()
    kc = np.empty((n_lanes, N_CONST))
    sc = np.empty((n_lanes, N_SENSOR))
    for q in range(n_lanes):
        fill_substep_constants(kc, q, P[q], dt / substeps)
        fill_sensor_constants(sc, q, P[q])
        if gain != 1.0:  # the gain acts after the supply limit: k sat(v) = sat_kvmax(k v)
            kc[q, C_VMAX] = kc[q, C_VMAX] * gain
    held = np.zeros((n_lanes, max(delay, 1)))  # v[n - delay .. n - 1], ring buffer
    cur_i = np.zeros(n_lanes)
    cur_w = np.zeros(n_lanes)
    cur_th = np.full(n_lanes, th0)
    cur_z = np.zeros(n_lanes)
    volts = np.zeros(n_lanes)
    x = np.zeros((n_lanes, max(nx, 1)))
    faulted = np.zeros(n_lanes, dtype=np.bool_)
    cp0 = C[0]
    for j in range(ref.shape[0]):
        t = j * dt
        r = j // rec
        keep = j % rec == 0
        inj = inj_a * math.sin(inj_w * t) if inj_a != 0.0 else 0.0
        for q in range(n_lanes):
            n1 = 0.0
            n2 = 0.0
            if sc[q, S_NOISE] > 0.0 or sc[q, S_INOISE] > 0.0:
                n1, n2 = gauss_pair(seeds[q], j)
            th_seen = cur_th[q] if j < k_wire else math.nan
            y, _v, fault = sensor_fast(sc, q, th_seen, n1, ideal)
            cur = cur_i[q] + sc[q, S_INOISE] * n2
            if fault or (ideal and j >= k_wire):
                faulted[q] = True
            if faulted[q]:
                v = 0.0
            else:
                cp = cp0 if shared else C[q]
                xq = x[q]
                if j == 0:
                    controller_init(kind, cp, xq, ref[j], y, cur)
                v = controller_step(kind, cp, xq, ref[j], y, cur, t)
            if delay > 0:
                slot = j % delay
                volts[q] = gain * held[q, slot]
                held[q, slot] = v
            else:
                volts[q] = gain * v
            if inj_a != 0.0:
                volts[q] = volts[q] + inj
            if keep:
                if mask & REC_ANGLE:
                    o_th[q, r] = cur_th[q]
                if mask & REC_SPEED:
                    o_w[q, r] = cur_w[q]
                if mask & REC_CURRENT:
                    o_i[q, r] = cur_i[q]
                if mask & REC_VOLTAGE:
                    o_v[q, r] = v
                if mask & REC_MEASURED:
                    o_y[q, r] = y if not faulted[q] else math.nan
                if mask & REC_FAULT:
                    o_f[q, r] = faulted[q]
        advance_lanes(kc, cur_i, cur_w, cur_th, cur_z, volts, torque[j], j < k_spring, substeps)


@njit(cache=True, parallel=True)
def _run_batch(
    P,
    kind,
    C,
    nx,
    ref,
    torque,
    seeds,
    dt,
    substeps,
    rec,
    mask,
    k_spring,
    k_wire,
    ideal,
    th0,
    gain,
    delay,
    inj_a,
    inj_w,
    o_th,
    o_w,
    o_i,
    o_v,
    o_y,
    o_f,
):
    n = P.shape[0]
    n_groups = (n + LANES - 1) // LANES
    for g in prange(n_groups):
        a = g * LANES
        b = min(a + LANES, n)
        cg = C if C.shape[0] == 1 else C[a:b]
        _run_group(
            P[a:b],
            kind,
            cg,
            nx,
            ref,
            torque,
            seeds[a:b],
            dt,
            substeps,
            rec,
            mask,
            k_spring,
            k_wire,
            ideal,
            th0,
            gain,
            delay,
            inj_a,
            inj_w,
            o_th[a:b],
            o_w[a:b],
            o_i[a:b],
            o_v[a:b],
            o_y[a:b],
            o_f[a:b],
        )


def _plant_matrix(plants, options: SimOptions) -> np.ndarray:
    if isinstance(plants, ThrottleParams):
        plants = [plants]
    if isinstance(plants, np.ndarray):
        P = np.array(plants, dtype=np.float64, ndmin=2)
        if P.ndim != 2 or P.shape[1] != len(PLANT_FIELDS):
            raise SimulationError(
                f"plants: expected shape (N, {len(PLANT_FIELDS)}) plant vectors, got {P.shape}"
            )
    else:
        linear = options.plant == "linear"
        P = np.stack([plant_vector(p, linear=linear, friction=options.friction) for p in plants])
    bad = ~np.isfinite(P)
    bad[:, WS] &= P[:, WS] != np.inf  # w_stribeck = inf: no Stribeck drop (1/inf = 0)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise SimulationError(f"plants: non-finite {PLANT_FIELDS[col]} in row {row}")
    return np.ascontiguousarray(P)


def _check_substep(P: np.ndarray, h: float) -> None:
    limit = max_stable_substep(P)
    if h > limit:
        raise SimulationError(
            f"substeps: a plant sub-step of {h:.3g} s is too coarse for the hard-stop/bristle "
            f"stiffness (needs <= {limit:.3g} s); raise substeps"
        )


def _events(scenario: Scenario) -> tuple[int, int]:
    def k(t: float) -> int:
        return int(math.ceil(t / scenario.sample_time_s - 1e-9)) if math.isfinite(t) else 2**62

    return k(scenario.spring_failure_s), k(scenario.wire_break_s)


@dataclass(frozen=True)
class _Prepared:
    P: np.ndarray
    C: np.ndarray
    seeds: np.ndarray
    k_spring: int
    k_wire: int
    n_rec: int


def _prepare(design, plants, scenario, options, seeds, controller_params) -> _Prepared:
    if design.spec.sample_time_s != scenario.sample_time_s:
        raise SimulationError(
            f"sample_time_s: controller designed for {design.spec.sample_time_s} s but the "
            f"scenario is sampled at {scenario.sample_time_s} s"
        )
    P = _plant_matrix(plants, options)
    if scenario.sensor_noise_V is not None:
        P[:, NOISE] = scenario.sensor_noise_V
    variants = np.unique(P[:, [NONLIN, FRIC]], axis=0)
    if variants.shape[0] > 1:
        raise SimulationError(
            "plants: all rows of a batch must share the friction model and "
            "the linear/nonlinear flag"
        )
    n = P.shape[0]
    try:
        seeds_arr = np.array(np.broadcast_to(np.asarray(seeds), (n,)), dtype=np.uint64)
    except ValueError:
        raise SimulationError(f"seeds: expected one seed or {n}") from None
    C = np.ascontiguousarray(
        np.atleast_2d(design.params if controller_params is None else controller_params),
        dtype=np.float64,
    )
    if C.shape[1] != design.params.size or C.shape[0] not in (1, n):
        raise SimulationError(f"controller_params: expected (1 or {n}, {design.params.size})")
    if C.flags.writeable:
        # read-only as a design's own parameters are: numba compiles the batch kernel once
        # per argument type, and a writable C (given controller_params) was a second
        # signature, compiled again on a first run (about 25 s of CPU)
        C = C.view()
        C.flags.writeable = False
    _check_substep(P, scenario.sample_time_s / options.substeps)
    k_spring, k_wire = _events(scenario)
    rec = options.record_every
    return _Prepared(P, C, seeds_arr, k_spring, k_wire, (scenario.n_samples + rec - 1) // rec)


def _empty_outputs(m: int, n_rec: int, signals: tuple[str, ...]) -> list[np.ndarray]:
    outs: list[np.ndarray] = []
    for name in SIGNALS:
        cols = n_rec if name in signals else 0
        outs.append(np.zeros((m, cols), dtype=np.bool_ if name == "fault" else np.float64))
    return outs


def _mask(signals: tuple[str, ...]) -> int:
    return sum(1 << k for k, name in enumerate(SIGNALS) if name in signals)


def _run_block(design, scenario, options, prep: _Prepared, start, stop, outs) -> None:
    c_block = prep.C if prep.C.shape[0] == 1 else prep.C[start:stop]
    _run_batch(
        prep.P[start:stop],
        design.kind,
        c_block,
        design.n_states,
        scenario.ref,
        scenario.torque,
        prep.seeds[start:stop],
        scenario.sample_time_s,
        options.substeps,
        options.record_every,
        _mask(options.signals),
        prep.k_spring,
        prep.k_wire,
        options.ideal_sensor,
        scenario.initial_angle,
        options.loop_gain,
        options.loop_delay_samples,
        options.injection_V,
        options.injection_rad_s,
        *outs,
    )


def _result(design, scenario, options, prep: _Prepared, start, stop, outs) -> BatchResult:
    rec = options.record_every
    signals = {
        name: (arr if name in options.signals else None)
        for name, arr in zip(SIGNALS, outs, strict=True)
    }
    return BatchResult(
        time_s=np.arange(prep.n_rec) * scenario.sample_time_s * rec,
        ref_rad=scenario.ref[::rec].copy(),
        **signals,
        seeds=prep.seeds[start:stop].copy(),
        plants=prep.P[start:stop].copy(),
        controller=design,
        scenario=scenario,
        options=options,
    )


def iter_batch(
    design: ControllerDesign,
    plants: Sequence[ThrottleParams] | np.ndarray,
    scenario: Scenario,
    *,
    options: SimOptions | None = None,
    seeds: np.ndarray | Sequence[int] | int = 0,
    block: int = 2048,
    controller_params: np.ndarray | None = None,
    reuse_outputs: bool = False,
) -> Iterator[BatchResult]:
    """Simulate a batch block by block (for progress reporting and bounded memory).

    Parameters are those of :func:`simulate_batch`; yields one :class:`BatchResult` per
    block of at most ``block`` plants, in order. With ``reuse_outputs`` every block is
    recorded into the same arrays (each block's signals overwrite the previous block's:
    for a consumer done with a block before it asks for the next, as the Monte Carlo is),
    which spares allocating and faulting in fresh memory for every block; the values are
    the same.
    """
    options = options or SimOptions()
    prep = _prepare(design, plants, scenario, options, seeds, controller_params)
    n = prep.P.shape[0]
    shared = _empty_outputs(min(block, n), prep.n_rec, options.signals) if reuse_outputs else None
    for start in range(0, n, block):
        stop = min(start + block, n)
        if shared is None:
            outs = _empty_outputs(stop - start, prep.n_rec, options.signals)
        else:  # every recorded sample of every row is written: nothing stale is left
            outs = [a[: stop - start] for a in shared]
        _run_block(design, scenario, options, prep, start, stop, outs)
        yield _result(design, scenario, options, prep, start, stop, outs)


def simulate_batch(
    design: ControllerDesign,
    plants: Sequence[ThrottleParams] | np.ndarray,
    scenario: Scenario,
    *,
    options: SimOptions | None = None,
    seeds: np.ndarray | Sequence[int] | int = 0,
    controller_params: np.ndarray | None = None,
) -> BatchResult:
    """Simulate N closed loops that differ in plant parameters (and noise seeds).

    Parameters
    ----------
    design : ControllerDesign
        The controller (designed once, e.g. on the nominal model).
    plants : sequence of ThrottleParams or ndarray, shape (N, len(PLANT_FIELDS))
        One plant per run; arrays are rows of :func:`~throttlelab.plant.plant_vector`. All
        rows share the friction model and the linear/nonlinear flag.
    scenario : Scenario
        Demand and events, shared by all runs.
    options : SimOptions, optional
        Plant variant, sub-steps, sensor, recording.
    seeds : int or array of N ints
        Seeds of the sensor-noise streams (one per run).
    controller_params : ndarray, shape (N, n_params), optional
        Per-run controller parameter vectors (default: ``design.params`` for all).

    Returns
    -------
    BatchResult
        Arrays of shape (N, n_recorded).
    """
    options = options or SimOptions()
    prep = _prepare(design, plants, scenario, options, seeds, controller_params)
    n = prep.P.shape[0]
    outs = _empty_outputs(n, prep.n_rec, options.signals)
    _run_block(design, scenario, options, prep, 0, n, outs)
    return _result(design, scenario, options, prep, 0, n, outs)


def simulate(
    design: ControllerDesign,
    params: ThrottleParams,
    scenario: Scenario,
    *,
    options: SimOptions | None = None,
    seed: int = 0,
) -> SimResult:
    """Simulate one closed loop; see :func:`simulate_batch` for the parameters."""
    return simulate_batch(design, [params], scenario, options=options, seeds=seed).row(0)
