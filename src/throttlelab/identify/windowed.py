"""Multiple shooting of a closed-loop log: the loop simulated over short windows.

Over a long log the closed loop simulated from the reference with stick-slip friction
drifts away from the logged one (a break-away a sample early, a stick a little higher,
and every later sample differs), and its cost reacts erratically to small parameter
changes: no gradient a Gauss-Newton step can use. Cut the log into windows of
``window_s`` and start the loop afresh in each window from the *logged* state, and the
divergence is bounded by one window's length and the cost is smooth in the parameters.

At the start of each window:

* the plate's angle is the logged angle; its speed is the slope of a straight line
  through the logged angles within ``speed_span_s`` either side (zero where those lie
  within three noise steps of one another: the plate is at rest, stuck); the armature
  current is the logged current (without one: the replay's, below);
* the controller's state is the one the ECU had: :func:`controller_replay` runs the
  controller over the whole log from its own initialisation at the first sample, reading
  the *logged* reference, angle and current (the inputs the ECU's controller read). On a
  log at the controller's rate this is the ECU's state exactly (its voltage is the logged
  one to the last bit). On a slower log (10 ms at a 1 ms loop) the controller is not
  given interpolated angles between logged samples (an observer fed a noise-free straight
  line drifts 0.7 A and 0.7 rad/s rms from the ECU's estimates over the car log's first
  10 s); the plant of the initial set, put at the logged state at every logged sample,
  runs under the controller's voltage in between and the controller reads its simulated
  sensor. The
  ECU's state is then known only as well as the noise it saw between logged samples
  allows (0.5 A, 0.7 rad/s rms in the observer there: docs/field_logs.md).

The sensor noise that drives the simulated loop is the counter-based stream of the
simulator (:func:`throttlelab.plant.gauss_pair` at the global sample number), the same in
every evaluation (common random numbers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import _jitcache  # noqa: F401  (before the first @njit: sets the kernel cache folder)
from ..controllers.base import ControllerDesign
from ..controllers.kernels import controller_init, controller_step
from ..plant import (
    N_CONST,
    N_SENSOR,
    advance_lanes,
    fill_sensor_constants,
    fill_substep_constants,
)
from ..stepper import MODE_CLOSED_LOOP, _sample

__all__ = ["WINDOW_S", "controller_replay", "run_windows", "window_starts", "window_states"]

#: Default window of the fit through the controller [s] (measured on the car log and the
#: tests' logs: docs/field_logs.md).
WINDOW_S = 0.2


@njit(cache=True)
def _replay(
    K,
    S,
    kind,
    cp,
    n_states,
    ref,
    logged,
    angle,
    current,
    has_current,
    speed,
    seed,
    h,
    substeps,
    starts,
    X,
    Z,
):
    """The controller on the logged inputs, the plant of ``K`` between logged samples."""
    x = np.zeros(max(n_states, 1))
    st = np.zeros(4)
    vv = np.zeros(1)
    volts = np.empty(ref.size)
    w = 0
    for j in range(ref.size):
        if logged[j]:  # the plant at the logged state, the controller reads the log
            st[0] = current[j] if has_current else st[0]
            st[1] = speed[j]
            st[2] = angle[j]
            st[3] = 0.0
        if j == 0:  # the ECU initialises its controller from the first logged sample
            controller_init(kind, cp, x, ref[0], angle[0], current[0])
        while w < starts.size and starts[w] == j:
            X[w, :] = x
            Z[w, 0] = st[0]
            Z[w, 1] = st[1]
            Z[w, 2] = st[2]
            w += 1
        if logged[j]:
            v = controller_step(kind, cp, x, ref[j], angle[j], current[j], j * h)
            vv[0] = v
            advance_lanes(K, st[0:1], st[1:2], st[2:3], st[3:4], vv, 0.0, True, substeps)
        else:  # between logged samples: the loop with the simulated sensor
            _y, _sv, _c, v, _f = _sample(
                K,
                S,
                st,
                vv,
                kind,
                cp,
                x,
                MODE_CLOSED_LOOP,
                ref[j],
                0.0,
                seed,
                j,
                j * h,
                False,
                True,
                True,
                0.0,
                substeps,
                False,
                False,
            )
        volts[j] = v
    return volts


def controller_replay(
    design: ControllerDesign,
    P_row: np.ndarray,
    ref: np.ndarray,
    *,
    logged: np.ndarray,
    angle: np.ndarray,
    current: np.ndarray | None,
    speed: np.ndarray,
    starts: np.ndarray,
    seed: int,
    substeps: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run ``design``'s controller on the logged inputs, one value per controller sample.

    At every grid sample the log has, the controller reads the logged angle and current
    (the values the ECU's controller read) and the plant ``P_row`` is set to the logged
    state (angle, speed, current); between logged samples (a log slower than the
    controller) the plant runs under the controller's voltage and the controller reads
    its simulated sensor (noise of ``seed``), so the controller's state (an observer's
    estimates, filters) evolves as it does on a valve, not on interpolated inputs.

    Parameters
    ----------
    design : ControllerDesign
        The controller (its constants as the ECU ran them).
    P_row : ndarray, shape (len(PLANT_FIELDS),)
        The plant between logged samples (the initial set).
    ref : ndarray, shape (n,)
        Reference per grid sample [rad].
    logged : ndarray of bool, shape (n,), keyword-only
        Whether the log has the grid sample (the first must be).
    angle, current : ndarray, shape (n,), keyword-only
        Measured angle [rad] and current [A] at the logged grid samples (``current``
        None: no current logged; the plant's own current is kept).
    speed : ndarray, shape (n,), keyword-only
        Plate speed at the logged grid samples [rad/s] (:func:`window_states`).
    starts : ndarray of int, keyword-only
        Grid samples (ascending) at which the state is wanted.
    seed : int, keyword-only
        Seed of the simulated sensor noise between logged samples.
    substeps : int, keyword-only
        Plant sub-steps per grid sample.

    Returns
    -------
    states : ndarray, shape (len(starts), n_states)
        The controller's state before each of ``starts`` (at sample 0: after its
        initialisation from the first logged sample).
    plant : ndarray, shape (len(starts), 3)
        Current [A], speed [rad/s] and angle [rad] of the plant at each of ``starts``.
    voltage : ndarray, shape (n,)
        The controller's output per sample [V] (the ECU's, on a log at its rate).
    """
    h = float(design.spec.sample_time_s)
    K = np.empty((1, N_CONST))
    S = np.empty((1, N_SENSOR))
    P_row = np.asarray(P_row, dtype=np.float64)
    fill_substep_constants(K, 0, P_row, h / substeps)
    fill_sensor_constants(S, 0, P_row)
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    X = np.zeros((starts.size, max(design.n_states, 1)))
    Z = np.zeros((starts.size, 3))
    has_current = current is not None
    cur = np.zeros(ref.size) if current is None else current
    volts = _replay(
        K,
        S,
        design.kind,
        np.asarray(design.params, dtype=np.float64),
        design.n_states,
        np.ascontiguousarray(ref, dtype=np.float64),
        np.ascontiguousarray(logged, dtype=np.bool_),
        np.ascontiguousarray(angle, dtype=np.float64),
        np.ascontiguousarray(cur, dtype=np.float64),
        has_current,
        np.ascontiguousarray(speed, dtype=np.float64),
        np.uint64(seed),
        h,
        int(substeps),
        starts,
        X,
        Z,
    )
    return X, Z, volts


def window_starts(n_log: int, dt_log: float, window_s: float) -> np.ndarray:
    """Log sample numbers at which windows of ``window_s`` [s] start (the first is 0)."""
    step = max(int(round(window_s / dt_log)), 1)
    return np.arange(0, max(n_log - 1, 1), step, dtype=np.int64)


def window_states(
    time_s: np.ndarray, angle: np.ndarray, *, noise_rad: float, speed_span_s: float = 5e-3
) -> np.ndarray:
    """Estimated plate speed [rad/s] at every logged sample, shape (n,).

    The least-squares slope of the logged angles within ``speed_span_s`` either side (at
    least one sample either side); zero where those angles lie within ``3 noise_rad`` of
    one another (the plate at rest).
    """
    t = np.asarray(time_s, dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    k = max(int(round(speed_span_s / dt)), 1)
    return _speeds(t, np.asarray(angle, dtype=np.float64), k, 3.0 * float(noise_rad))


@njit(cache=True)
def _speeds(t, y, k, rest):
    n = t.size
    out = np.zeros(n)
    for s in range(n):
        lo, hi = max(s - k, 0), min(s + k, n - 1)
        tm = t[lo : hi + 1].mean()
        ym = y[lo : hi + 1].mean()
        num = 0.0
        den = 0.0
        for q in range(lo, hi + 1):
            num += (t[q] - tm) * (y[q] - ym)
            den += (t[q] - tm) ** 2
        if den > 0.0 and y[lo : hi + 1].max() - y[lo : hi + 1].min() > rest:
            out[s] = num / den
    return out


@njit(cache=True)
def _windows(K, S, kind, cp, ref, seed, h, substeps, starts, stops, X0, Z0, th_out, i_out, v_out):
    n_rows = K.shape[0]
    st = np.zeros(4)
    volts = np.zeros(1)
    x = np.zeros(X0.shape[1])
    for r in range(n_rows):
        kc = K[r : r + 1]
        sc = S[r : r + 1]
        for w in range(starts.size):
            st[0] = Z0[w, 0]
            st[1] = Z0[w, 1]
            st[2] = Z0[w, 2]
            st[3] = 0.0
            x[:] = X0[w]
            for j in range(starts[w], stops[w]):
                th_out[r, j] = st[2]
                i_out[r, j] = st[0]
                _y, _sv, _c, v, _f = _sample(
                    kc,
                    sc,
                    st,
                    volts,
                    kind,
                    cp,
                    x,
                    MODE_CLOSED_LOOP,
                    ref[j],
                    0.0,
                    seed,
                    j,
                    j * h,
                    False,
                    True,
                    True,
                    0.0,
                    substeps,
                    False,
                    False,
                )
                v_out[r, j] = v
        last = stops[-1]
        if last < th_out.shape[1]:  # the final grid point: the state after the last sample
            th_out[r, last] = st[2]
            i_out[r, last] = st[0]
            v_out[r, last] = v_out[r, last - 1]


def run_windows(
    design: ControllerDesign,
    P: np.ndarray,
    ref: np.ndarray,
    *,
    seed: int,
    substeps: int,
    starts: np.ndarray,
    states: np.ndarray,
    plant: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop of each plant row simulated window by window (module docstring).

    Parameters
    ----------
    design : ControllerDesign
        The controller; its sample time is the grid ``h``.
    P : ndarray, shape (N, len(PLANT_FIELDS))
        Plant rows (one friction model); their ``noise`` column drives the sensor.
    ref : ndarray, shape (n,)
        Reference per grid sample [rad].
    seed : int, keyword-only
        Seed of the sensor noise (the same stream in every call).
    substeps : int, keyword-only
        Plant sub-steps per grid sample.
    starts : ndarray of int, keyword-only
        Grid samples at which the windows start (ascending, the first 0).
    states : ndarray, shape (W, n_states), keyword-only
        The controller's state at each start (:func:`controller_replay`).
    plant : ndarray, shape (W, 3), keyword-only
        Armature current [A], plate speed [rad/s] and angle [rad] at each start
        (:func:`controller_replay`).

    Returns
    -------
    angle, current, voltage : ndarray, shape (N, n)
        True plate angle [rad] and armature current [A] at the start of each grid sample,
        and the voltage applied over it [V].
    """
    P = np.ascontiguousarray(P, dtype=np.float64)
    n_rows, n = P.shape[0], ref.size
    h = float(design.spec.sample_time_s)
    K = np.empty((n_rows, N_CONST))
    S = np.empty((n_rows, N_SENSOR))
    for r in range(n_rows):
        fill_substep_constants(K, r, P[r], h / substeps)
        fill_sensor_constants(S, r, P[r])
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    stops = np.append(starts[1:], n - 1).astype(np.int64)
    th, cur, volts = (np.empty((n_rows, n)) for _ in range(3))
    _windows(
        K,
        S,
        design.kind,
        np.asarray(design.params, dtype=np.float64),
        np.ascontiguousarray(ref, dtype=np.float64),
        np.uint64(seed),
        h,
        int(substeps),
        starts,
        stops,
        np.ascontiguousarray(states),
        np.ascontiguousarray(plant),
        th,
        cur,
        volts,
    )
    return th, cur, volts
