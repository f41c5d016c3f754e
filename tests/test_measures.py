"""Tests of throttlelab.measures on signals with closed-form measures."""

import math

import numpy as np
import pytest
from scipy import signal

from throttlelab import measures as ms
from throttlelab.pole_choice import settling_time_of_poles

DT = 1e-3


def _time(t_end, dt=DT):
    n = round(t_end / dt)
    return np.linspace(0.0, n * dt, n + 1)


def _first_order(t, *, tau, t_step=0.0, initial=0.0, final=1.0):
    x = np.clip(t - t_step, 0.0, None)
    return initial + (final - initial) * (1.0 - np.exp(-x / tau))


def _second_order(t, *, zeta, wn):
    wd = wn * math.sqrt(1.0 - zeta**2)
    k = zeta / math.sqrt(1.0 - zeta**2)
    return 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + k * np.sin(wd * t))


# --------------------------------------------------------------------------- settling time
@pytest.mark.parametrize("tau", [0.01, 0.05, 0.2])
def test_settling_first_order_tau_ln20(tau):
    t = _time(2.0)
    y = _first_order(t, tau=tau)
    got = ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0)
    assert got == pytest.approx(tau * math.log(20.0), rel=2e-4)


def test_settling_first_order_delayed_step_between_samples():
    tau, t_step = 0.05, 0.2005  # step half-way between two samples
    t = _time(1.5)
    y = _first_order(t, tau=tau, t_step=t_step, initial=0.3, final=0.8)
    got = ms.settling_time(t, y, t_step=t_step, initial=0.3, final=0.8)
    assert got == pytest.approx(tau * math.log(20.0), rel=2e-4)


def test_settling_step_down_mirrored():
    tau, t_step, y0, y1 = 0.04, 0.1, 1.3, 0.2
    t = _time(1.0)
    y = _first_order(t, tau=tau, t_step=t_step, initial=y0, final=y1)
    got = ms.settling_time(t, y, t_step=t_step, initial=y0, final=y1)
    assert got == pytest.approx(tau * math.log(20.0), rel=2e-4)
    assert ms.overshoot(t, y, t_step=t_step, initial=y0, final=y1) == 0.0
    # band 2 %: exp(-x / tau) = 0.02
    got2 = ms.settling_time(t, y, t_step=t_step, initial=y0, final=y1, band=0.02)
    assert got2 == pytest.approx(tau * math.log(50.0), rel=2e-4)


def test_settling_never_enters_band_is_inf():
    t = _time(1.0)
    y = np.full_like(t, 0.5)
    assert ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0) == math.inf
    # enters the band, then leaves it before the end of the record
    y2 = _first_order(t, tau=0.02)
    y2[-10:] = 0.8
    assert ms.settling_time(t, y2, t_step=0.0, initial=0.0, final=1.0) == math.inf


def test_settling_already_in_band_is_zero():
    t = _time(0.5)
    y = np.full_like(t, 1.01)
    assert ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0) == 0.0


def test_settling_underdamped_matches_pole_settling_time():
    zeta, wn = 0.3, 20.0
    t = _time(2.0, dt=1e-4)
    y = _second_order(t, zeta=zeta, wn=wn)
    wd = wn * math.sqrt(1 - zeta**2)
    poles = [complex(-zeta * wn, wd), complex(-zeta * wn, -wd)]
    got = ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0)
    assert got == pytest.approx(settling_time_of_poles(poles), rel=1e-4)


# --------------------------------------------------------------------------- overshoot
@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6])
def test_overshoot_underdamped_second_order(zeta):
    wn = 20.0
    t = _time(3.0, dt=1e-4)
    y = _second_order(t, zeta=zeta, wn=wn)
    expected = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    assert ms.overshoot(t, y, t_step=0.0, initial=0.0, final=1.0) == pytest.approx(
        expected, rel=1e-4
    )


def test_overshoot_step_down_and_delayed():
    zeta, wn, t_step, y0, y1 = 0.4, 15.0, 0.3, 1.3, 0.2
    t = _time(3.0, dt=1e-4)
    y = y0 + (y1 - y0) * _second_order(np.clip(t - t_step, 0.0, None), zeta=zeta, wn=wn)
    y[t < t_step] = y1 - 0.5  # pre-step excursions must not count
    expected = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    got = ms.overshoot(t, y, t_step=t_step, initial=y0, final=y1)
    assert got == pytest.approx(expected, rel=1e-4)


def test_overshoot_zero_for_first_order():
    t = _time(1.0)
    y = _first_order(t, tau=0.05)
    assert ms.overshoot(t, y, t_step=0.0, initial=0.0, final=1.0) == 0.0


# --------------------------------------------------------------------------- steady state
def test_steady_state_error_constant_offset():
    t = _time(2.0)
    ref = 0.7
    assert ms.steady_state_error(t, np.full_like(t, ref - 0.003), ref, window_s=0.5) == (
        pytest.approx(0.003, abs=1e-12)
    )
    assert ms.steady_state_error(t, np.full_like(t, ref + 0.003), ref, window_s=0.5) == (
        pytest.approx(-0.003, abs=1e-12)
    )
    ref_arr = 0.5 + 0.1 * t
    y = ref_arr - 0.002
    assert ms.steady_state_error(t, y, ref_arr, window_s=0.3) == pytest.approx(0.002, abs=1e-12)


def test_steady_state_error_only_last_window():
    t = _time(2.0)
    y = np.where(t < 1.5, 0.0, 0.99)
    assert ms.steady_state_error(t, y, 1.0, window_s=0.4) == pytest.approx(0.01, abs=1e-12)


def test_steady_state_abs_error_of_sine():
    a, f = 0.002, 10.0
    t = _time(2.0, dt=1e-5)
    y = 1.0 + a * np.sin(2 * np.pi * f * t)
    # signed mean over whole periods is 0, mean absolute is 2 a / pi
    assert ms.steady_state_error(t, y, 1.0, window_s=1.0) == pytest.approx(0.0, abs=1e-9)
    assert ms.steady_state_abs_error(t, y, 1.0, window_s=1.0) == pytest.approx(
        2 * a / math.pi, rel=1e-5
    )


# --------------------------------------------------------------------------- ideal difference
def test_ideal_difference_sine():
    a, f = 0.004, 10.0
    t = _time(1.0)
    y_ideal = _first_order(t, tau=0.05)
    y = y_ideal + a * np.sin(2 * np.pi * f * t)
    max_d, rms_d = ms.ideal_difference(t, y, y_ideal)
    assert max_d == pytest.approx(a, rel=1e-9)
    assert rms_d == pytest.approx(a / math.sqrt(2.0), rel=1e-9)
    # window bounds half a sample outside 0.2 .. 0.7 s so that exactly five periods count
    max_w, rms_w = ms.ideal_difference(t, y, y_ideal, t_start=0.2 - DT / 2, t_end=0.7 + DT / 2)
    assert max_w == pytest.approx(a, rel=1e-9)
    assert rms_w == pytest.approx(a / math.sqrt(2.0), rel=1e-9)


# --------------------------------------------------------------------------- saturation
def test_saturated_sine_voltage():
    amp, f, limit, dt = 20.0, 5.0, 12.0, 1e-5
    t = _time(1.0, dt=dt)  # five whole periods
    u = np.clip(amp * np.sin(2 * np.pi * f * t), -limit, limit)
    # |sin| >= 12/20 for a fraction 1 - (2/pi) arcsin(0.6) of each period
    frac = 1.0 - 2.0 / math.pi * math.asin(limit / amp)
    n_edges = 4 * 5
    assert ms.time_in_saturation(t, u, limit=limit) == pytest.approx(frac * 1.0, abs=n_edges * dt)
    assert ms.saturated_fraction(t, u, limit=limit) == pytest.approx(frac, abs=n_edges * dt)
    assert ms.peak_abs(u) == 12.0
    assert ms.time_in_saturation(t, 0.5 * u, limit=limit) == 0.0


def test_time_in_saturation_sample_hold():
    t = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    u = np.array([12.0, 5.0, -12.0, -12.0, 12.0])
    # samples 0, 2, 3 saturated: 0.1 + 0.3 + 0.4; the last sample counts nothing
    assert ms.time_in_saturation(t, u, limit=12.0) == pytest.approx(0.8)
    assert ms.saturated_fraction(t, u, limit=12.0) == pytest.approx(0.8)


# --------------------------------------------------------------------------- limit cycles
def _wave(kind, phase):
    """Unit-amplitude periodic waves of ``phase`` (cycles)."""
    if kind == "sine":
        return np.sin(2 * np.pi * phase)
    if kind == "square":
        return signal.square(2 * np.pi * phase)
    if kind == "triangle":
        return signal.sawtooth(2 * np.pi * phase, width=0.5)
    if kind == "sawtooth":
        return signal.sawtooth(2 * np.pi * phase)
    if kind == "stick_slip":  # slow creep up, fast slip down
        return signal.sawtooth(2 * np.pi * phase, width=0.85)
    # "dwell": stuck at -1, fast slip to +1, stuck, fast slip back
    x = np.mod(phase, 1.0)
    return np.interp(x, [0.0, 0.4, 0.5, 0.9, 1.0], [-1.0, -1.0, 1.0, 1.0, -1.0])


@pytest.mark.parametrize("kind", ["sine", "square", "triangle", "sawtooth", "stick_slip", "dwell"])
@pytest.mark.parametrize("freq", [7.0, 23.0])
def test_limit_cycle_waves(kind, freq):
    a, offset = 0.01, 0.65
    t = _time(3.0)
    y = offset + a * _wave(kind, freq * t + 0.1)
    y[t < 0.5] = 0.2  # transient before the window
    lc = ms.limit_cycle(t, y, t_start=1.0)
    assert lc.present
    assert lc.amplitude == pytest.approx(a, rel=0.01)
    assert lc.frequency_hz == pytest.approx(freq, rel=0.01)
    assert lc.cycles >= int(2.0 * freq) - 1
    assert lc.frequency_consistent
    assert lc.fft_frequency_hz == pytest.approx(freq, rel=0.05)


def test_limit_cycle_too_few_cycles():
    a = 0.01
    t = _time(3.0)
    y = a * np.sin(2 * np.pi * 0.8 * t)  # 1.6 cycles in the window t >= 1
    lc = ms.limit_cycle(t, y, t_start=1.0)
    assert not lc.present
    assert math.isnan(lc.frequency_hz)
    assert lc.amplitude == pytest.approx(a, rel=0.01)
    assert ms.limit_cycle(t, y, t_start=1.0, min_cycles=1).present


def test_limit_cycle_below_threshold_and_constant():
    t = _time(2.0)
    y = 0.3 + 0.01 * np.sin(2 * np.pi * 7.0 * t)
    lc = ms.limit_cycle(t, y, t_start=0.5, threshold=0.02)
    assert not lc.present
    assert math.isnan(lc.frequency_hz)
    assert lc.amplitude == pytest.approx(0.01, rel=0.01)
    flat = ms.limit_cycle(t, np.full_like(t, 0.3), t_start=0.5)
    assert not flat.present
    assert flat.amplitude == 0.0


def test_limit_cycle_chatter_rejected_by_hysteresis():
    a, f = 0.01, 7.0
    t = _time(3.0)
    rng = np.random.default_rng(0)
    y = a * np.sin(2 * np.pi * f * t) + 1e-4 * rng.standard_normal(t.size)
    lc = ms.limit_cycle(t, y, t_start=0.0)
    assert lc.frequency_hz == pytest.approx(f, rel=0.01)


# --------------------------------------------------------------------------- step metrics
def test_step_metrics_all_fields():
    tau, t_step, y0, y1 = 0.05, 0.1, 0.2, 1.0
    t = _time(2.0)
    y_ideal = _first_order(t, tau=tau, t_step=t_step, initial=y0, final=y1)
    a = 0.001
    y = y_ideal + a * np.sin(2 * np.pi * 10.0 * (t - t_step)) * (t >= t_step)
    u = np.clip(20.0 * np.exp(-(t - t_step) / tau), 0.0, 12.0) * (t >= t_step)
    m = ms.step_metrics(
        t,
        y,
        t_step=t_step,
        initial=y0,
        final=y1,
        u=u,
        u_limit=12.0,
        y_ideal=y_ideal,
        window_s=1.0 + DT / 2,  # the last ten whole periods of the sine
    )
    assert isinstance(m, ms.StepMetrics)
    assert m.max_ideal_difference_rad == pytest.approx(a, rel=1e-6)
    assert m.rms_ideal_difference_rad == pytest.approx(a / math.sqrt(2.0), rel=1e-3)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-7)
    assert m.peak_voltage_V == 12.0
    # 20 exp(-x / tau) >= 12 for x <= tau ln(20/12); sample hold adds up to one sample
    assert m.saturation_time_s == pytest.approx(tau * math.log(20.0 / 12.0), abs=DT)
    assert 0.0 < m.overshoot_fraction < a / (y1 - y0) + 1e-12
    assert 0.0 < m.settling_time_s < 0.2
    with pytest.raises(AttributeError):
        m.settling_time_s = 1.0  # frozen


def test_step_metrics_former_names_and_output_keys():
    # a first-order step against a copy offset by a known constant: difference a everywhere
    t = _time(1.0)
    y = _first_order(t, tau=0.05)
    a = 0.003
    m = ms.step_metrics(t, y + a, t_step=0.0, initial=0.0, final=1.0, y_ideal=y)
    assert m.max_ideal_difference_rad == pytest.approx(a, rel=1e-9)
    assert m.rms_ideal_difference_rad == pytest.approx(a, rel=1e-9)
    # the former names read the same values and cannot be set
    assert m.max_ideal_difference == m.max_ideal_difference_rad
    assert m.rms_ideal_difference == m.rms_ideal_difference_rad
    with pytest.raises(AttributeError):
        m.max_ideal_difference = 0.0
    # the JSON outputs (simulate --json "metrics", the studio's table) keep their keys
    d = m.as_dict()
    assert list(d) == [
        "settling_time_s",
        "overshoot_fraction",
        "steady_state_error",
        "max_ideal_difference",
        "rms_ideal_difference",
        "peak_voltage_V",
        "saturation_time_s",
    ]
    assert d["max_ideal_difference"] == pytest.approx(a, rel=1e-9)


def test_step_metrics_optional_nan():
    t = _time(1.0)
    y = _first_order(t, tau=0.05)
    m = ms.step_metrics(t, y, t_step=0.0, initial=0.0, final=1.0)
    assert m.settling_time_s == pytest.approx(0.05 * math.log(20.0), rel=2e-4)
    for name in ("max_ideal_difference_rad", "rms_ideal_difference_rad", "peak_voltage_V"):
        assert math.isnan(getattr(m, name))
    assert math.isnan(m.saturation_time_s)
    m2 = ms.step_metrics(t, y, t_step=0.0, initial=0.0, final=1.0, u=np.full_like(t, -3.0))
    assert m2.peak_voltage_V == 3.0
    assert math.isnan(m2.saturation_time_s)


# --------------------------------------------------------------------------- bad inputs
def _tyu():
    t = _time(1.0)
    return t, _first_order(t, tau=0.05)


def test_bad_lengths_and_nan():
    t, y = _tyu()
    with pytest.raises(ValueError, match="y"):
        ms.settling_time(t, y[:-1], t_step=0.0, initial=0.0, final=1.0)
    y_nan = y.copy()
    y_nan[5] = np.nan
    with pytest.raises(ValueError, match="y"):
        ms.overshoot(t, y_nan, t_step=0.0, initial=0.0, final=1.0)
    with pytest.raises(ValueError, match="y_ideal"):
        ms.ideal_difference(t, y, y[:-2])
    with pytest.raises(ValueError, match="u"):
        ms.time_in_saturation(t, y[:3], limit=12.0)
    with pytest.raises(ValueError, match="ref"):
        ms.steady_state_error(t, y, y[:4], window_s=0.1)
    with pytest.raises(ValueError, match="y"):
        ms.limit_cycle(t, np.vstack([y, y]), t_start=0.0)
    with pytest.raises(ValueError, match="u"):
        ms.peak_abs([])


def test_bad_time_vector():
    t, y = _tyu()
    t_bad = t.copy()
    t_bad[10] = t_bad[9]
    with pytest.raises(ValueError, match="t"):
        ms.settling_time(t_bad, y, t_step=0.0, initial=0.0, final=1.0)
    t_nan = t.copy()
    t_nan[3] = np.nan
    with pytest.raises(ValueError, match="t"):
        ms.ideal_difference(t_nan, y, y)
    with pytest.raises(ValueError, match="t"):
        ms.saturated_fraction(t[:1], y[:1], limit=12.0)


def test_bad_windows_and_options():
    t, y = _tyu()
    with pytest.raises(ValueError, match="t_start"):
        ms.ideal_difference(t, y, y, t_start=2.0)
    with pytest.raises(ValueError, match="t_start"):
        ms.limit_cycle(t, y, t_start=5.0)
    with pytest.raises(ValueError, match="window_s"):
        ms.steady_state_error(t, y, 1.0, window_s=0.0)
    with pytest.raises(ValueError, match="t_step"):
        ms.settling_time(t, y, t_step=3.0, initial=0.0, final=1.0)
    with pytest.raises(ValueError, match="final"):
        ms.settling_time(t, y, t_step=0.0, initial=1.0, final=1.0)
    with pytest.raises(ValueError, match="band"):
        ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0, band=1.5)
    with pytest.raises(ValueError, match="limit"):
        ms.time_in_saturation(t, y, limit=0.0)
    with pytest.raises(ValueError, match="tol"):
        ms.time_in_saturation(t, y, limit=12.0, tol=-1.0)
    with pytest.raises(ValueError, match="min_cycles"):
        ms.limit_cycle(t, y, t_start=0.0, min_cycles=0)
    with pytest.raises(ValueError, match="u"):
        ms.step_metrics(t, y, t_step=0.0, initial=0.0, final=1.0, u_limit=12.0)
