#!/usr/bin/env python
"""Closed-loop simulation benchmark: throttlelab vs python-control vs a scipy hybrid reference.

One closed loop, three implementations, one script run:

* PI controller at h = 1 ms (zero-order hold, clamping anti-windup), gains from
  ``design("pi", p, settling_time_s=0.4)``;
* the nonlinear throttle plant (stick-slip friction with a Stribeck drop, one-sided
  spring-damper hard stops, 12 V supply limit), default parameters;
* the ``step`` scenario: ref 0.2 rad for t < 1 s, then 1.3 rad; 2 s; plate at rest at th = 0.

(a) throttlelab ``simulate_batch`` (compiled, parallel), N = 1 (nominal), 1000 and 10,000
    Monte Carlo plants (first ``len(PERTURBABLE_FIELDS)`` columns scaled by
    ``1 + 0.05 N(0, 1)``, seeded, ``T_static >= T_coulomb`` kept).
(b) the same loop as a discrete-time ``control.nlsys`` (dt = 0.1 ms, one plant sub-step per
    update, the PI update every 10th step), written here in plain Python from the model
    equations, simulated with ``control.input_output_response``.
(c) scipy ``solve_ivp`` on the continuous-time, event-driven hybrid model (the exact
    reference): stick/slip and the hard stops are modes switched by events; the PI runs
    at the 1 ms samples with the voltage held in between.

Then: agreement checks (final angle, 5 % settling time) with PASS/FAIL and a non-zero exit
status on failure; speeds and ratios; a table on stdout and a JSON record.

Usage::

    python benchmarks/bench_simulate.py [--quick] [--out FILE]

See ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import atexit
import hashlib
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_simulate.json"

SUBSTEPS = 10  # plant sub-steps per control sample (all three implementations)
SIGMA = 0.05  # Monte Carlo relative standard deviation
MC_SEED = 20240607  # Monte Carlo seed
CEILING_RATE = 2.7e8  # plant sub-steps/s of a hand-written numba kernel of this loop
TARGET_RATE = 1e8  # throttlelab N = 10,000 target [sub-steps/s], both cores
TARGET_VS_PC = 600.0  # throttlelab N = 10,000 target speed-up over python-control

# Agreement tolerances, stated before looking at the numbers:
# a and b implement the same discrete scheme (expected agreement ~1e-9 rad or better);
# c is the continuous-time hybrid model, against which the 0.1 ms fixed-step scheme has a
# discretisation error (first order in the sub-step for the stick/slip switching).
TOL_FINAL_AB = 0.01  # rad
TOL_FINAL_C = 0.02  # rad, a-c and b-c
TOL_SETTLE_AB = 1e-3  # s (one control sample)
TOL_SETTLE_C = 0.02  # s (5 % of the 0.4 s design settling time)
EXPECTED_AB = 1e-9  # rad, what "the same scheme" should give (reported, not a PASS/FAIL)

SCIPY_METHOD = "RK45"  # see README: accurate to ~1e-10 rad here; DOP853 is ~1.7x faster
SCIPY_RTOL = 1e-8
SCIPY_ATOL = 1e-10


# ----------------------------------------------------------------------------- helpers
def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def _proc_stat_busy() -> tuple[float, float] | None:
    """(busy, total) CPU seconds of the whole machine so far, from /proc/stat."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    hz = os.sysconf("SC_CLK_TCK")
    return (sum(v) - v[3] - v[4]) / hz, sum(v) / hz  # idle and iowait are not busy


#: Re-measuring a series that other processes disturbed (set from the command line).
POLICY = {"retries": 0, "idle_wait_s": 0.0, "wait_budget_s": 0.0, "waited_s": 0.0}
OTHER_CORES_LIMIT = 0.1  # a series with more "other" load than this counts as disturbed


def wait_idle(max_s: float) -> float:
    """Wait (up to ``max_s``, within the wait budget) until the CPUs are idle; seconds waited."""
    t0 = time.perf_counter()
    limit = min(max_s, POLICY["wait_budget_s"] - POLICY["waited_s"])
    while time.perf_counter() - t0 < limit:
        busy = cpu_busy_fraction(1.0)
        if busy is None or busy * (os.cpu_count() or 1) <= OTHER_CORES_LIMIT:
            break
    waited = time.perf_counter() - t0
    POLICY["waited_s"] += waited
    return waited


def _series(fn, repeats: int):
    """Run ``fn`` ``repeats`` times: (wall times [s], last result, load of the series)."""
    times, out = [], None
    s0, c0, w0 = _proc_stat_busy(), os.times(), time.perf_counter()
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    wall = time.perf_counter() - w0
    c1, s1 = os.times(), _proc_stat_busy()
    own = (c1.user - c0.user + c1.system - c0.system) / wall
    load = {"series_wall_s": wall, "own_cores": own, "other_cores": None}
    if s0 is not None and s1 is not None:
        load["other_cores"] = max((s1[0] - s0[0]) / wall - own, 0.0)
    return times, out, load


def _timed(fn, repeats: int):
    """Time a series of ``repeats`` calls; return (wall times [s], last result, load info).

    The load info covers the whole series: the cores this process kept busy
    (``own_cores``) and those that *other* processes kept busy meanwhile
    (``other_cores`` = machine busy - own, from /proc/stat at 10 ms resolution). A series
    with ``other_cores`` above ``OTHER_CORES_LIMIT`` was disturbed: with ``POLICY``
    retries it is measured again after waiting for idle CPUs, and the least disturbed
    attempt is kept; every attempt stays in ``load["attempts"]``.
    """
    attempts = []
    out = None
    for k in range(1 + POLICY["retries"]):
        waited = wait_idle(POLICY["idle_wait_s"]) if POLICY["idle_wait_s"] > 0 else 0.0
        times, out, load = _series(fn, repeats)
        attempts.append({"times_s": times, "median_s": _median(times), "waited_s": waited, **load})
        if (load["other_cores"] or 0.0) <= OTHER_CORES_LIMIT:
            break
        if k < POLICY["retries"] and POLICY["waited_s"] >= POLICY["wait_budget_s"]:
            break
    best = min(range(len(attempts)), key=lambda j: attempts[j]["other_cores"] or 0.0)
    chosen = attempts[best]
    load = {k: chosen[k] for k in ("series_wall_s", "own_cores", "other_cores")}
    load["chosen_attempt"] = best
    load["attempts"] = attempts
    return chosen["times_s"], out, load


def _exe() -> str:
    """The interpreter, relative to the working directory when it lies below it."""
    try:
        rel = os.path.relpath(sys.executable)
    except ValueError:
        return sys.executable
    return sys.executable if rel.startswith("..") else rel


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def source_info() -> dict:
    """Which throttlelab code was measured: git HEAD, local changes, a hash of the sources."""
    root = HERE.parent
    info: dict = {}
    try:
        run = {"cwd": root, "capture_output": True, "text": True, "timeout": 10}
        head = subprocess.run(["git", "rev-parse", "HEAD"], **run)
        info["git_head"] = head.stdout.strip() or None
        st = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain"], **run)
        info["git_status_porcelain"] = st.stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        info["git_head"] = None
    h = hashlib.sha256()
    src = root / "src" / "throttlelab"
    for path in sorted(src.rglob("*.py")):
        h.update(str(path.relative_to(src)).encode() + b"\0" + path.read_bytes())
    info["src_sha256"] = h.hexdigest()
    return info


def cpu_busy_fraction(seconds: float = 1.0) -> float | None:
    """Fraction of all CPUs busy over ``seconds`` (from /proc/stat) while this process sleeps."""

    def sample():
        f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        v = [int(x) for x in f]
        return sum(v), v[3] + v[4]  # total, idle + iowait

    try:
        t0, i0 = sample()
        time.sleep(seconds)
        t1, i1 = sample()
    except (OSError, ValueError, IndexError):
        return None
    return 1.0 - (i1 - i0) / max(t1 - t0, 1)


def machine_info() -> dict:
    import control
    import numba
    import scipy

    return {
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "cpu_model": _cpu_model(),
        "cpu_count_os": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "numba": numba.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "numba_threads": numba.get_num_threads(),
        "numba_threading_layer": _threading_layer(),
        "loadavg_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "numba_threading_layer_env": os.environ.get("NUMBA_THREADING_LAYER"),
        "env": {
            k: os.environ[k]
            for k in ("NUMBA_CACHE_DIR", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS")
            if k in os.environ
        },
    }


def _threading_layer():
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        return None


def setup():
    """Nominal parameters, PI design, step scenario (shared by a, b and c)."""
    from throttlelab.controllers import design
    from throttlelab.params import default_params
    from throttlelab.scenarios import build_scenario

    p = default_params()
    d = design("pi", p, settling_time_s=0.4)
    sc = build_scenario("step")
    return p, d, sc


def pi_gains(d) -> tuple[float, float, float, float]:
    """``(Kp, Ki, h, v_max)`` of a ``pi`` design, whatever layout its parameter vector has.

    throttlelab has packed the PI as ``[Kp, Ki, h, v_max]`` (its own kernel) and as a
    1-state discrete LTI system ``I+ = I + h ref - h angle``, ``u = Ki I + Kp ref - Kp
    angle`` (the shared linear kernel); either is read by parameter name, and anything
    that is not this plain PI (dither, offset, a different structure) is refused, since
    (b) and (c) below model exactly that PI.
    """
    vals = dict(zip(d.param_names, map(float, d.params), strict=True))
    if "Kp [V/rad]" in vals:
        return vals["Kp [V/rad]"], vals["Ki [V/(rad s)]"], vals["h [s]"], vals["v_max [V]"]
    if "D[ref]" in vals and vals.get("n") == 1.0:
        h, kp = vals["h [s]"], vals["D[ref]"]
        plain = (
            vals["A[0,0]"] == 1.0
            and vals["B[0,ref]"] == h
            and vals["B[0,angle]"] == -h
            and vals["B[0,current]"] == 0.0
            and vals["E[0]"] == 0.0
            and vals["D[angle]"] == -kp
            and vals["D[current]"] == 0.0
            and vals["u0 [V]"] == 0.0
            and vals["aw"] == 0.0
            and vals["dither amplitude [V]"] == 0.0
        )
        if plain:
            return kp, vals["C[0]"], h, vals["v_max [V]"]
    raise ValueError(f"design {d.id!r}: not the plain PI this benchmark models (parameters {vals})")


def monte_carlo_plants(P0: np.ndarray, n: int, seed: int = MC_SEED) -> np.ndarray:
    """``n`` rows of ``P0`` with the perturbable columns scaled by ``1 + SIGMA N(0, 1)``."""
    from throttlelab.plant import PERTURBABLE_FIELDS, PLANT_FIELDS

    rng = np.random.default_rng(seed)
    m = len(PERTURBABLE_FIELDS)
    P = np.tile(P0, (n, 1))
    P[:, :m] *= 1.0 + SIGMA * rng.standard_normal((n, m))
    ts, tc = PLANT_FIELDS.index("T_static"), PLANT_FIELDS.index("T_coulomb")
    P[:, ts] = np.maximum(P[:, ts], P[:, tc])
    return P


# ----------------------------------------------------------------------------- (a) throttlelab
def cold_compile_time() -> dict:
    """Import + first call in a fresh interpreter with an empty numba cache (full compile)."""
    code = r"""
import json, time
t0 = time.perf_counter()
import numpy as np
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.plant import plant_vector
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate_batch, _run_batch
t1 = time.perf_counter()
p = default_params(); d = design("pi", p, settling_time_s=0.4); sc = build_scenario("step")
P = np.tile(plant_vector(p), (2, 1))
o = SimOptions(sensor="ideal", signals=("angle_rad", "voltage_V"))
t2 = time.perf_counter(); simulate_batch(d, P, sc, options=o); t3 = time.perf_counter()
simulate_batch(d, P, sc, options=o); t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_call_s": t3 - t2, "second_call_s": t4 - t3,
                  "cache_hits": sum(_run_batch.stats.cache_hits.values()),
                  "cache_misses": sum(_run_batch.stats.cache_misses.values())}))
"""
    with tempfile.TemporaryDirectory(prefix="numba_cold_") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        wall = time.perf_counter() - t0
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["compile_s"] = out["first_call_s"] - out["second_call_s"]
    out["process_wall_s"] = wall
    return out


def bench_throttlelab(p, d, sc, ns: list[int], repeats: dict[int, int], all_signals_n: int):
    t_imp = time.perf_counter()
    import numba

    from throttlelab.plant import plant_vector
    from throttlelab.simulator import SimOptions, _run_batch, simulate_batch

    import_s = time.perf_counter() - t_imp
    opts = SimOptions(sensor="ideal", signals=("angle_rad", "voltage_V"))
    opts_all = SimOptions(sensor="ideal")  # all signals
    P0 = plant_vector(p)
    n_samples = sc.n_samples

    # Warm-up: first call (cache load, or compile when there is no valid cache), 2 rows.
    warm_P = np.tile(P0, (2, 1))
    t0 = time.perf_counter()
    simulate_batch(d, warm_P, sc, options=opts)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate_batch(d, warm_P, sc, options=opts)
    second = time.perf_counter() - t0
    stats = _run_batch.stats
    warm = {
        "import_s": import_s,
        "first_call_2rows_s": first,
        "second_call_2rows_s": second,
        "load_or_compile_s": first - second,
        "cache_hits": int(sum(stats.cache_hits.values())),
        "cache_misses": int(sum(stats.cache_misses.values())),
        "cache_path": stats.cache_path,
    }
    warm["first_call_was"] = "cache load" if warm["cache_misses"] == 0 else "compile"

    runs = {}
    nominal = None
    for n in ns:
        P = P0[None, :].copy() if n == 1 else monte_carlo_plants(P0, n)
        times, res, load = _timed(lambda P=P: simulate_batch(d, P, sc, options=opts), repeats[n])
        med = _median(times)
        runs[str(n)] = {
            "N": n,
            "signals": list(opts.signals),
            "repeats": len(times),
            "times_s": times,
            "median_s": med,
            "min_s": min(times),
            "substeps_per_s": n * n_samples * SUBSTEPS / med,
            "load": load,
            "final_angle_rad": {
                "mean": float(res.angle_rad[:, -1].mean()),
                "min": float(res.angle_rad[:, -1].min()),
                "max": float(res.angle_rad[:, -1].max()),
            },
        }
        if n == 1:
            nominal = res
        del res
    all_sig = None
    if all_signals_n:
        n = all_signals_n
        P = monte_carlo_plants(P0, n)
        times, res, load = _timed(lambda: simulate_batch(d, P, sc, options=opts_all), repeats[n])
        del res
        med = _median(times)
        all_sig = {
            "N": n,
            "signals": list(opts_all.signals),
            "repeats": len(times),
            "times_s": times,
            "median_s": med,
            "min_s": min(times),
            "substeps_per_s": n * n_samples * SUBSTEPS / med,
            "load": load,
        }
    return {
        "threads": numba.get_num_threads(),
        "warmup": warm,
        "runs": runs,
        "all_signals": all_sig,
        "nominal_time_s": nominal.time_s,
        "nominal_angle": nominal.angle_rad[0].copy(),
        "nominal_voltage": nominal.voltage_V[0].copy(),
    }


# ----------------------------------------------------------------------------- shared physics
class Physics:
    """Plate-side constants of the nominal plant, from ThrottleParams (plain floats)."""

    def __init__(self, p):
        self.Ra, self.La, self.Kt, self.Ke = p.Ra, p.La, p.Kt, p.Ke
        self.Jx, self.kv, self.ks, self.T_preload = p.Jx, p.kv, p.ks, p.T_preload
        self.T_coulomb, self.T_static, self.w_stribeck = p.T_coulomb, p.T_static, p.w_stribeck
        self.k_stop, self.c_stop = p.k_stop, p.c_stop
        self.th_min, self.th_max, self.v_max = p.th_min, p.th_max, p.v_max

    def slide_level(self, speed: float) -> float:
        """g(|w|) = T_c + (T_s - T_c) exp(-(w/w_s)^2)."""
        x = speed / self.w_stribeck
        return self.T_coulomb + (self.T_static - self.T_coulomb) * math.exp(-x * x)


def pi_step(e: float, integ: float, Kp: float, Ki: float, h: float, vmax: float):
    """PI with clamping anti-windup: returns (v, new integral)."""
    u = Kp * e + Ki * integ
    if u > vmax:
        v, windup = vmax, e > 0.0
    elif u < -vmax:
        v, windup = -vmax, e < 0.0
    else:
        v, windup = u, False
    if not windup:
        integ = integ + h * e
    return v, integ


# ----------------------------------------------------------------------------- (b) python-control
def make_control_system(p, d):
    """The closed loop as a discrete-time ``control.nlsys`` with dt = one plant sub-step.

    State ``x = [i, w, th, I, v_held, k]``: plant current/speed/angle, PI integrator, the
    held voltage and the sub-step counter ``k``; input: the reference; outputs: th, v_held.
    At ``k % SUBSTEPS == 0`` the PI computes a new voltage from the angle at that instant;
    then one plant sub-step runs with the held voltage:

    1. current, exactly for held v and w: ``i+ = i_ss + (i - i_ss) exp(-hs Ra/La)``;
    2. speed, symplectic Euler with implicit stick-slip: ``Ta`` = all torques except
       friction and viscous (motor ``Kt i+``, spring, pre-load, stop at the old th, w),
       ``ws = w + hs Ta/Jx``, bound ``T_static`` if ``w == 0`` else ``g(|w|)``; stick if
       ``|ws| <= hs bound/Jx`` else ``w+ = (ws - sign(ws) hs bound/Jx)/(1 + hs kv/Jx)``;
    3. angle ``th+ = th + hs w+``.
    """
    import control

    ph = Physics(p)
    Kp, Ki, h, vmax_c = pi_gains(d)
    hs = h / SUBSTEPS
    ea = math.exp(-hs * ph.Ra / ph.La)
    Ra, Ke, Kt, Jx, kv, ks, Tpre = ph.Ra, ph.Ke, ph.Kt, ph.Jx, ph.kv, ph.ks, ph.T_preload
    Ts, kst, cst, thmin, thmax, vsup = (
        ph.T_static,
        ph.k_stop,
        ph.c_stop,
        ph.th_min,
        ph.th_max,
        ph.v_max,
    )
    slide = ph.slide_level

    def update(t, x, u, params):
        i, w, th, integ, v, k = x
        if k % SUBSTEPS == 0:  # control sample: new held voltage
            v, integ = pi_step(u[0] - th, integ, Kp, Ki, h, vmax_c)
        va = min(max(v, -vsup), vsup)  # H-bridge limit
        i_ss = (va - Ke * w) / Ra
        i = i_ss + (i - i_ss) * ea
        if th > thmax:
            tstop = max(kst * (th - thmax) + cst * w, 0.0)
        elif th < thmin:
            tstop = min(kst * (th - thmin) + cst * w, 0.0)
        else:
            tstop = 0.0
        ta = Kt * i - ks * th - Tpre - tstop
        ws = w + hs * ta / Jx
        bound = Ts if w == 0.0 else slide(abs(w))
        lim = hs * bound / Jx
        if abs(ws) <= lim:
            w = 0.0
        else:
            w = (ws - math.copysign(lim, ws)) / (1.0 + hs * kv / Jx)
        th = th + hs * w
        return np.array([i, w, th, integ, v, k + 1.0])

    def output(t, x, u, params):
        return np.array([x[2], x[4]])

    sys_ = control.nlsys(
        update,
        output,
        inputs=["ref"],
        outputs=["th", "v"],
        states=["i", "w", "th", "I", "v_held", "k"],
        dt=hs,
        name="throttle_pi",
    )
    return sys_, hs


def bench_control(p, d, sc, repeats: int):
    import control

    t0 = time.perf_counter()
    sys_, hs = make_control_system(p, d)
    build_s = time.perf_counter() - t0
    n_sub = sc.n_samples * SUBSTEPS
    T = np.arange(n_sub + 1) * hs  # 0 .. 2 s: n_sub updates
    U = np.append(np.repeat(sc.ref, SUBSTEPS), sc.ref[-1])
    X0 = [0.0, 0.0, sc.initial_angle, 0.0, 0.0, 0.0]

    def run():
        return control.input_output_response(sys_, T, U, X0, t_eval=T, return_states=True)

    times, res, load = _timed(run, repeats)
    med = _median(times)
    th = np.asarray(res.states[2])
    v = np.asarray(res.states[4])
    return {
        "build_s": build_s,
        "repeats": len(times),
        "times_s": times,
        "median_s": med,
        "min_s": min(times),
        "substeps": n_sub,
        "load": load,
        "substeps_per_s": n_sub / med,
        # the angle at the control samples t_k and the voltage held over [t_k, t_k + h)
        "angle": th[:-1:SUBSTEPS].copy(),
        "voltage": v[1::SUBSTEPS].copy(),
        "angle_end": float(th[-1]),
    }


# ----------------------------------------------------------------------------- (c) scipy hybrid
class HybridReference:
    """Event-driven hybrid model of the plant, integrated by ``solve_ivp`` sample by sample.

    Modes: ``stuck`` (w == 0 held, only the current evolves) or sliding with direction
    ``s = +/-1`` (friction ``-s g(|w|)``); stop region ``-1`` (th < th_min), ``0`` (free)
    or ``+1`` (th > th_max), where the one-sided spring-damper acts. Events:

    * sliding, ``w = 0`` (crossing against ``s``): stick if ``|Ta| <= T_static`` else slide
      in the direction of ``Ta``;
    * stuck, ``|Ta(i, th)| = T_static`` (reached from below): slide in the direction of Ta;
    * sliding, ``th = th_min`` / ``th = th_max``: switch the stop region (the stop force is
      discontinuous there through its damper term, so it is an event, not part of a smooth
      RHS).

    Everything is terminal; after an event the integration restarts from the event state
    (w set exactly to 0, th exactly to the stop) in the new mode.
    """

    MAX_SEGMENTS = 200  # per control interval (a Zeno guard)

    def __init__(self, p, method=SCIPY_METHOD, rtol=SCIPY_RTOL, atol=SCIPY_ATOL):
        self.ph = Physics(p)
        self.method, self.rtol, self.atol = method, rtol, atol
        self.v = 0.0
        self.s = 0  # 0 = stuck, +/-1 = sliding direction
        self.region = 0

    # --- torques
    def stop_torque(self, th, w, region):
        ph = self.ph
        if region > 0:
            return max(ph.k_stop * (th - ph.th_max) + ph.c_stop * w, 0.0)
        if region < 0:
            return min(ph.k_stop * (th - ph.th_min) + ph.c_stop * w, 0.0)
        return 0.0

    def applied(self, i, th, w, region):
        """Ta: all torques except friction and viscous."""
        ph = self.ph
        return ph.Kt * i - ph.ks * th - ph.T_preload - self.stop_torque(th, w, region)

    # --- right-hand sides
    def rhs_slide(self, t, y):
        ph = self.ph
        i, w, th = y
        ta = self.applied(i, th, w, self.region)
        return [
            (self.v - ph.Ra * i - ph.Ke * w) / ph.La,
            (ta - ph.kv * w - self.s * ph.slide_level(abs(w))) / ph.Jx,
            w,
        ]

    def rhs_stuck(self, t, y):
        ph = self.ph
        return [(self.v - ph.Ra * y[0]) / ph.La, 0.0, 0.0]

    # --- events (built once; the direction attributes are set per mode)
    def _make_events(self):
        ph = self.ph

        def ev_w(t, y):
            return y[1]

        def ev_min(t, y):
            return y[2] - ph.th_min

        def ev_max(t, y):
            return y[2] - ph.th_max

        def ev_break_pos(t, y):
            return self.applied(y[0], y[2], 0.0, self.region) - ph.T_static

        def ev_break_neg(t, y):
            return self.applied(y[0], y[2], 0.0, self.region) + ph.T_static

        for ev in (ev_w, ev_min, ev_max, ev_break_pos, ev_break_neg):
            ev.terminal = True
        ev_break_pos.direction = 1.0
        ev_break_neg.direction = -1.0
        return ev_w, ev_min, ev_max, ev_break_pos, ev_break_neg

    def simulate(self, d, sc):
        """Closed loop over the scenario. Returns a dict of records and solver counters."""
        from scipy.integrate import solve_ivp

        ph = self.ph
        Kp, Ki, h, vmax_c = pi_gains(d)
        ev_w, ev_min, ev_max, ev_bp, ev_bn = self._make_events()
        y = np.array([0.0, 0.0, float(sc.initial_angle)])
        self.s = 0
        self.region = -1 if y[2] < ph.th_min else (1 if y[2] > ph.th_max else 0)
        integ = 0.0
        n = sc.n_samples
        angle = np.empty(n)
        volts = np.empty(n)
        nfev = segments = 0
        events = {"stick": 0, "reverse": 0, "break": 0, "stop": 0}
        for k in range(n):
            t0, t1 = k * h, (k + 1) * h
            angle[k] = y[2]
            v, integ = pi_step(float(sc.ref[k]) - y[2], integ, Kp, Ki, h, vmax_c)
            self.v = min(max(v, -ph.v_max), ph.v_max)
            volts[k] = v
            t = t0
            for _ in range(self.MAX_SEGMENTS):
                if self.s == 0:  # stuck: does the load already exceed the static bound?
                    ta = self.applied(y[0], y[2], 0.0, self.region)
                    if abs(ta) > ph.T_static:
                        self.s = 1 if ta > 0.0 else -1
                        events["break"] += 1
                if self.s == 0:
                    fun, evs = self.rhs_stuck, (ev_bp, ev_bn)
                else:
                    ev_w.direction = -float(self.s)
                    ev_min.direction = 1.0 if self.region < 0 else -1.0
                    ev_max.direction = -1.0 if self.region > 0 else 1.0
                    fun, evs = self.rhs_slide, (ev_w, ev_min, ev_max)
                sol = solve_ivp(
                    fun, (t, t1), y, method=self.method, rtol=self.rtol, atol=self.atol, events=evs
                )
                nfev += sol.nfev
                segments += 1
                if sol.status == -1:
                    raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
                if sol.status == 0:  # reached t1
                    y = sol.y[:, -1].copy()
                    break
                # an event fired: find which one and switch mode
                hit = [(te[0], j) for j, te in enumerate(sol.t_events) if te.size]
                t, j = min(hit)
                y = sol.y_events[j][0].copy()
                if self.s == 0:  # break-away
                    y[1] = 0.0
                    self.s = 1 if j == 0 else -1
                    events["break"] += 1
                elif j == 0:  # speed reached zero
                    y[1] = 0.0
                    ta = self.applied(y[0], y[2], 0.0, self.region)
                    if abs(ta) <= ph.T_static:
                        self.s = 0
                        events["stick"] += 1
                    else:
                        self.s = 1 if ta > 0.0 else -1
                        events["reverse"] += 1
                else:  # stop boundary
                    bound = ph.th_min if j == 1 else ph.th_max
                    y[2] = bound
                    # the event directions make each crossing one-way: out of the free
                    # range when free, back into it when beyond the stop
                    self.region = (-1 if j == 1 else 1) if self.region == 0 else 0
                    events["stop"] += 1
                if t >= t1:
                    break
            else:
                raise RuntimeError(
                    f"more than {self.MAX_SEGMENTS} mode switches in one sample at t = {t0}"
                )
        return {
            "angle": angle,
            "voltage": volts,
            "angle_end": float(y[2]),
            "nfev": int(nfev),
            "segments": int(segments),
            "events": events,
        }


def bench_scipy(p, d, sc, repeats: int, method: str = SCIPY_METHOD):
    ref = HybridReference(p, method=method)
    times, res, load = _timed(lambda: ref.simulate(d, sc), repeats)
    med = _median(times)
    n_sub = sc.n_samples * SUBSTEPS
    res.update(
        {
            "method": ref.method,
            "rtol": ref.rtol,
            "atol": ref.atol,
            "repeats": len(times),
            "times_s": times,
            "median_s": med,
            "min_s": min(times),
            "equivalent_substeps": n_sub,
            "substeps_per_s": n_sub / med,
            "rhs_evals_per_s": res["nfev"] / med,
            "load": load,
        }
    )
    return res


# ----------------------------------------------------------------------------- checks and report
def agreement(t, a, b, c):
    from throttlelab.measures import settling_time

    def settle(y):
        return float(settling_time(t, y, t_step=1.0, initial=0.2, final=1.3))

    fa, fb, fc = float(a["angle"][-1]), float(b["angle"][-1]), float(c["angle"][-1])
    sa, sb, sc_ = settle(a["angle"]), settle(b["angle"]), settle(c["angle"])

    def diff(x, y):
        return (
            abs(x - y) if math.isfinite(x) and math.isfinite(y) else (0.0 if x == y else math.inf)
        )

    checks = [
        ("final angle |a-b| [rad]", diff(fa, fb), TOL_FINAL_AB),
        ("final angle |a-c| [rad]", diff(fa, fc), TOL_FINAL_C),
        ("final angle |b-c| [rad]", diff(fb, fc), TOL_FINAL_C),
        ("settling time |a-b| [s]", diff(sa, sb), TOL_SETTLE_AB),
        ("settling time |a-c| [s]", diff(sa, sc_), TOL_SETTLE_C),
        ("settling time |b-c| [s]", diff(sb, sc_), TOL_SETTLE_C),
    ]
    return {
        "final_angle_time_s": float(t[-1]),
        "final_angle_rad": {"a_throttlelab": fa, "b_python_control": fb, "c_scipy_hybrid": fc},
        "angle_at_2s_rad": {"b_python_control": b["angle_end"], "c_scipy_hybrid": c["angle_end"]},
        "settling_time_s": {"a_throttlelab": sa, "b_python_control": sb, "c_scipy_hybrid": sc_},
        "max_abs_angle_diff_rad": {
            "a_b": float(np.max(np.abs(a["angle"] - b["angle"]))),
            "a_c": float(np.max(np.abs(a["angle"] - c["angle"]))),
            "b_c": float(np.max(np.abs(b["angle"] - c["angle"]))),
        },
        "max_abs_voltage_diff_V": {
            "a_b": float(np.max(np.abs(a["voltage"] - b["voltage"]))),
            "a_c": float(np.max(np.abs(a["voltage"] - c["voltage"]))),
        },
        "expected_a_b_rad": EXPECTED_AB,
        "checks": [
            {"name": n, "value": v, "tolerance": tol, "pass": bool(v <= tol)}
            for n, v, tol in checks
        ],
    }


def _fmt_s(x: float) -> str:
    return f"{x * 1e3:9.3f} ms" if x < 1.0 else f"{x:9.3f} s "


def _row(label: str, n: int, r: dict) -> str:
    oth = r["load"]["other_cores"]
    return (
        f"{label:<40} {n:>6} {r['repeats']:>4} {_fmt_s(r['median_s']):>12} "
        f"{_fmt_s(r['min_s']):>12} {r['substeps_per_s']:>12.3e} {r['load']['own_cores']:>5.2f}"
        f" {'n/a' if oth is None else f'{oth:.2f}':>6}"
    )


def report(res: dict) -> str:
    L = []
    m = res["machine"]
    L.append(
        "throttlelab closed-loop simulation benchmark "
        "(PI 1 ms, nonlinear stick-slip plant, 10 sub-steps, 2 s step)"
    )
    L.append(f"machine: {m['cpu_model']}, {m['cpu_count_os']} CPUs, {m['platform']}")
    L.append(
        f"python {m['python']}  numba {m['numba']}  numpy {m['numpy']}  scipy {m['scipy']}  "
        f"control {m['control']}  numba threads {m['numba_threads']}"
    )
    a = res["throttlelab"]
    w = a["warmup"]
    L.append("")
    L.append(
        f"throttlelab import {w['import_s']:.2f} s; first 2-row call "
        f"{w['first_call_2rows_s']:.3f} s ({w['first_call_was']}: hits {w['cache_hits']}, "
        f"misses {w['cache_misses']}), steady 2-row call {w['second_call_2rows_s'] * 1e3:.2f} ms"
    )
    cc = res.get("cold_compile")
    if cc:
        L.append(
            f"cold compile (fresh interpreter, empty cache): import {cc['import_s']:.2f} s, "
            f"first call {cc['first_call_s']:.2f} s, compile ~{cc['compile_s']:.2f} s"
        )
    L.append("")
    hdr = (
        f"{'implementation':<40} {'N':>6} {'rep':>4} {'median':>12} {'min':>12} "
        f"{'sub-steps/s':>12} {'cores':>5} {'others':>6}"
    )
    L.append(hdr)
    L.append("-" * len(hdr))
    L.append(
        "(cores: CPU cores this process kept busy during the series; others: cores other "
        "processes kept busy meanwhile)"
    )
    for r in a["runs"].values():
        L.append(_row("(a) throttlelab, angle+voltage", r["N"], r))
    if a["all_signals"]:
        r = a["all_signals"]
        L.append(_row("(a) throttlelab, all 6 signals", r["N"], r))
    b = res["python_control"]
    L.append(_row("(b) python-control nlsys (dt=0.1 ms)", 1, b))
    c = res["scipy"]
    L.append(_row(f"(c) scipy {c['method']} hybrid (events)", 1, c))
    L.append(
        f"    scipy: {c['nfev']} RHS evaluations, {c['segments']} solve_ivp segments, "
        f"events {c['events']}; rtol {c['rtol']:g}, atol {c['atol']:g}"
    )
    s = res["speed"]
    L.append("")
    L.append(
        f"speed (throttlelab N = {s['N']}: {s['throttlelab_rate']:.3e} sub-steps/s on "
        f"{a['threads']} threads)"
    )
    L.append(
        f"  vs python-control: {s['ratio_vs_python_control']:10.1f} x   "
        f"(target >= {TARGET_VS_PC:g} x: {'MET' if s['target_vs_pc_met'] else 'NOT MET'})"
    )
    L.append(f"  vs scipy hybrid:   {s['ratio_vs_scipy']:10.1f} x")
    L.append(
        f"  vs ceiling {CEILING_RATE:.1e}: {s['fraction_of_ceiling']:8.3f}   "
        f"(target rate >= {TARGET_RATE:.0e}: {'MET' if s['target_rate_met'] else 'NOT MET'})"
    )
    g = res["agreement"]
    L.append("")
    L.append(
        f"agreement (angle at the last recorded sample t = {g['final_angle_time_s']:.3f} s; "
        "5 % settling time of the 0.2 -> 1.3 rad step)"
    )
    fa, st = g["final_angle_rad"], g["settling_time_s"]
    L.append(
        f"  final angle [rad]:  a {fa['a_throttlelab']:.12f}  b {fa['b_python_control']:.12f}"
        f"  c {fa['c_scipy_hybrid']:.12f}"
    )
    L.append(
        f"  settling time [s]:  a {st['a_throttlelab']:.9f}  b {st['b_python_control']:.9f}"
        f"  c {st['c_scipy_hybrid']:.9f}"
    )
    md, mv = g["max_abs_angle_diff_rad"], g["max_abs_voltage_diff_V"]
    L.append(
        f"  max |angle diff| over the record [rad]: a-b {md['a_b']:.3e}  a-c {md['a_c']:.3e}"
        f"  b-c {md['b_c']:.3e};  max |voltage diff| [V]: a-b {mv['a_b']:.3e}"
        f"  a-c {mv['a_c']:.3e}"
    )
    for ch in g["checks"]:
        L.append(
            f"  {'PASS' if ch['pass'] else 'FAIL'}  {ch['name']:<26} {ch['value']:.3e}"
            f"  (tolerance {ch['tolerance']:g})"
        )
    L.append(
        f"  a-b same-scheme expectation ~{EXPECTED_AB:g} rad: "
        f"{'met' if md['a_b'] <= EXPECTED_AB else 'NOT met'} (max |a-b| = {md['a_b']:.3e})"
    )
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help="smoke test: N up to 1000, 1 repeat, no cold-compile measurement",
    )
    ap.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"JSON file (default {DEFAULT_OUT})"
    )
    ap.add_argument(
        "--scipy-method",
        default=SCIPY_METHOD,
        help=f"solve_ivp method of the hybrid reference (default {SCIPY_METHOD})",
    )
    ap.add_argument(
        "--fresh-cache",
        action="store_true",
        help="use an empty temporary numba cache (the first call then compiles); "
        "guards against a stale cache, see README",
    )
    ap.add_argument(
        "--retries",
        type=int,
        default=None,
        help="re-measure a series disturbed by other processes up to this many times "
        "(default 2; 0 with --quick)",
    )
    ap.add_argument(
        "--idle-wait",
        type=float,
        default=None,
        help="before each timed series wait up to this many seconds for idle CPUs "
        "(default 30; 0 with --quick); all waiting together is capped at 240 s",
    )
    args = ap.parse_args(argv)
    POLICY["retries"] = args.retries if args.retries is not None else (0 if args.quick else 2)
    POLICY["idle_wait_s"] = (
        args.idle_wait if args.idle_wait is not None else (0.0 if args.quick else 30.0)
    )
    POLICY["wait_budget_s"] = 240.0
    if args.fresh_cache:
        if "numba" in sys.modules:
            ap.error("--fresh-cache: numba already imported")
        cache_dir = tempfile.mkdtemp(prefix="numba_bench_")
        atexit.register(shutil.rmtree, cache_dir, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = cache_dir

    t_start = time.perf_counter()
    if args.quick:
        ns, reps = [1, 1000], {1: 1, 1000: 1}
        all_n, pc_rep, sp_rep = 1000, 1, 1
    else:
        ns, reps = [1, 1000, 10000], {1: 500, 1000: 5, 10000: 3}
        all_n, pc_rep, sp_rep = 10000, 3, 3

    res = {
        "benchmark": "bench_simulate",
        "command": " ".join([_exe(), *sys.argv]),
        "argv": sys.argv,
        "cwd": os.getcwd(),
        "quick": args.quick,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    busy = cpu_busy_fraction()
    res["cold_compile"] = None if args.quick else cold_compile_time()
    res["machine"] = machine_info()
    res["machine"]["cpu_busy_before_start"] = busy
    res["source"] = source_info()
    p, d, sc = setup()
    res["setup"] = {
        "scenario": sc.name,
        "samples": sc.n_samples,
        "sample_time_s": sc.sample_time_s,
        "substeps": SUBSTEPS,
        "duration_s": sc.duration_s,
        "pi_gains": dict(zip(("Kp", "Ki", "h", "v_max"), pi_gains(d), strict=True)),
        "design_kind": int(d.kind),
        "design_params": [float(x) for x in d.params],
        "design_param_names": list(d.param_names),
        "mc_sigma": SIGMA,
        "mc_seed": MC_SEED,
        "substeps_per_run": sc.n_samples * SUBSTEPS,
    }

    a = bench_throttlelab(p, d, sc, ns, reps, all_n)
    b = bench_control(p, d, sc, pc_rep)
    c = bench_scipy(p, d, sc, sp_rep, args.scipy_method)

    t = a.pop("nominal_time_s")
    a_rec = {"angle": a.pop("nominal_angle"), "voltage": a.pop("nominal_voltage")}
    b_rec = {k: b.pop(k) for k in ("angle", "voltage")} | {"angle_end": b["angle_end"]}
    c_rec = {k: c.pop(k) for k in ("angle", "voltage")} | {"angle_end": c["angle_end"]}
    res["agreement"] = agreement(t, a_rec, b_rec, c_rec)
    res["throttlelab"] = a
    res["python_control"] = b
    res["scipy"] = c

    n_big = max(ns)
    rate = a["runs"][str(n_big)]["substeps_per_s"]
    res["speed"] = {
        "N": n_big,
        "throttlelab_rate": rate,
        "python_control_rate": b["substeps_per_s"],
        "scipy_rate": c["substeps_per_s"],
        "ratio_vs_python_control": rate / b["substeps_per_s"],
        "ratio_vs_scipy": rate / c["substeps_per_s"],
        "fraction_of_ceiling": rate / CEILING_RATE,
        "ceiling_rate": CEILING_RATE,
        "target_rate": TARGET_RATE,
        "target_rate_met": bool(rate >= TARGET_RATE),
        "target_vs_python_control": TARGET_VS_PC,
        "target_vs_pc_met": bool(rate / b["substeps_per_s"] >= TARGET_VS_PC),
    }
    res["machine"]["numba_threading_layer"] = _threading_layer()
    res["machine"]["loadavg_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    res["timing_policy"] = {**POLICY, "other_cores_limit": OTHER_CORES_LIMIT}
    res["total_wall_s"] = time.perf_counter() - t_start

    print(report(res))
    series = [(f"(a) N={r['N']}", r) for r in res["throttlelab"]["runs"].values()]
    if res["throttlelab"]["all_signals"]:
        series.append(("(a) all signals", res["throttlelab"]["all_signals"]))
    series += [("(b) python-control", res["python_control"]), ("(c) scipy", res["scipy"])]
    disturbed = [
        f"{name} ({r['load']['other_cores']:.2f} cores)"
        for name, r in series
        if (r["load"]["other_cores"] or 0.0) > 0.1
    ]
    res["disturbed_series"] = disturbed
    if disturbed:
        print(
            "warning: other processes used the CPUs during "
            + ", ".join(disturbed)
            + ": those timings are pessimistic; rerun on an idle machine"
        )
    busy = res["machine"]["cpu_busy_before_start"]
    if busy is not None and busy > 0.1:
        print(
            f"warning: the CPUs were {busy:.0%} busy with other work just before the start: "
            "timings are pessimistic; rerun on an idle machine"
        )
    print(f"\ntotal wall time {res['total_wall_s']:.1f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")
    ok = all(ch["pass"] for ch in res["agreement"]["checks"])
    print("ALL CHECKS PASS" if ok else "SOME CHECKS FAILED")
    if not ok and res["agreement"]["max_abs_angle_diff_rad"]["a_b"] > 1e-3:
        print(
            "hint: a gross a-b disagreement with a cache-loaded kernel is the classic sign of a "
            "stale numba cache (numba does not invalidate a cached kernel when a function it "
            "calls in another file changes); rerun with --fresh-cache",
            file=sys.stderr,
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
