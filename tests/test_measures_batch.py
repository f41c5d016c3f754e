"""The batch measures (``throttlelab.measures.*_rows``) equal the scalar measures bit for bit.

Property-based (hypothesis): random batches of responses on uniform and non-uniform time
vectors, with the edge cases drawn on purpose (never settles, settles at the last sample,
constant rows, rows exactly on the band edge, negative steps, steps before, between and on
the samples). A second set of properties pins the scalar measures to the arithmetic they
had before the batch forms existed (reference implementations below), so that sharing the
kernels changed no number.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from throttlelab import measures as ms

EXAMPLES = settings(max_examples=300, deadline=None)
VALUES = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)


# --------------------------------------------------------------------------- strategies
@st.composite
def time_vectors(draw, *, min_size: int = 1) -> np.ndarray:
    """Strictly increasing time in s: uniform (as recorded) or with random spacing."""
    n = draw(st.integers(min_size, 60))
    t0 = draw(st.floats(-2.0, 2.0))
    if draw(st.booleans()):
        return t0 + np.arange(n) * draw(st.sampled_from([1e-3, 0.01, 0.37]))
    return t0 + np.cumsum(draw(arrays(float, n, elements=st.floats(1e-3, 0.5))))


@st.composite
def steps(draw) -> tuple[float, float]:
    """``(initial, final)``, different, steps up and down."""
    initial = draw(VALUES)
    size = draw(st.floats(0.01, 20.0)) * draw(st.sampled_from([1.0, -1.0]))
    return initial, initial + size


def _row(draw, kind: str, n: int, initial: float, final: float, tol: float) -> np.ndarray:
    if kind == "constant":
        value = draw(st.sampled_from([initial, final, final + tol, final - 2.0 * tol]))
        return np.full(n, value)
    if kind == "settles_at_last":  # outside the band up to the last sample
        y = np.full(n, final + draw(st.sampled_from([3.0, -3.0])) * tol)
        y[-1] = final + draw(st.floats(-1.0, 1.0)) * tol
        return y
    if kind == "never":  # the last sample is outside
        y = draw(arrays(float, n, elements=VALUES))
        y[-1] = final + draw(st.sampled_from([1.5, -1.5])) * tol
        return y
    if kind == "response":  # a decaying response with noise, crossing the band edges
        x = np.linspace(0.0, draw(st.floats(0.5, 8.0)), n)
        ripple = draw(st.floats(0.0, 3.0)) * tol * np.cos(draw(st.floats(1.0, 30.0)) * x)
        return final + (initial - final) * np.exp(-x) + ripple
    if kind == "band_edge":  # samples exactly on final +/- tol
        return final + draw(arrays(float, n, elements=st.sampled_from([-1.0, 0.0, 1.0]))) * tol
    return draw(arrays(float, n, elements=VALUES))


@st.composite
def step_batches(draw):
    """``(t, Y, t_step, initial, final, band)`` with Y of shape (N, R)."""
    t = draw(time_vectors())
    initial, final = draw(steps())
    band = draw(st.sampled_from([0.02, 0.05, 0.1, 0.3]))
    tol = band * abs(final - initial)
    kinds = ["constant", "settles_at_last", "never", "response", "band_edge", "random"]
    rows = [
        _row(draw, draw(st.sampled_from(kinds)), t.size, initial, final, tol)
        for _ in range(draw(st.integers(1, 6)))
    ]
    i = draw(st.integers(0, t.size - 1))
    where = draw(st.sampled_from(["on", "between", "before"]))
    if where == "before":
        t_step = float(t[0] - 1.0)
    elif where == "between" and i < t.size - 1:
        t_step = float(t[i] + 0.3 * (t[i + 1] - t[i]))
    else:
        t_step = float(t[i])
    return t, np.array(rows), t_step, initial, final, band


@st.composite
def voltage_batches(draw):
    """``(t, U, limits)``: voltages around and exactly at per-run limits (V)."""
    t = draw(time_vectors())
    n_runs = draw(st.integers(1, 6))
    limits = np.array(
        draw(st.lists(st.sampled_from([5.0, 12.0, 13.5]), min_size=n_runs, max_size=n_runs))
    )
    scale = st.sampled_from([-1.0, -1.0 + 1e-10, -0.5, 0.0, 0.999, 1.0, 1.2])
    U = draw(arrays(float, (n_runs, t.size), elements=scale)) * limits[:, None]
    return t, U, limits


def _same(a: object, b: object) -> bool:
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


# --------------------------------------------------------------------------- batch == scalar
@EXAMPLES
@given(step_batches())
def test_settling_and_overshoot_rows_equal_scalar(case):
    t, Y, t_step, initial, final, band = case
    step = {"t_step": t_step, "initial": initial, "final": final}
    got = ms.settling_time_rows(t, Y, band=band, **step)
    assert _same(got, [ms.settling_time(t, y, band=band, **step) for y in Y])
    for kind, hit in (
        ("never settles", np.isinf(got)),
        ("settled from the step", got == 0.0),
        ("settles between samples", np.isfinite(got) & (got > 0.0)),
    ):
        if hit.any():
            event(kind)
    got = ms.overshoot_rows(t, Y, **step)
    assert _same(got, [ms.overshoot(t, y, **step) for y in Y])


@EXAMPLES
@given(step_batches(), st.data())
def test_ideal_difference_rows_equal_scalar(case, data):
    t, Y, t_step, *_ = case
    lo = data.draw(st.one_of(st.none(), st.sampled_from([t_step, float(t[0]), float(t[-1])])))
    hi = data.draw(st.one_of(st.none(), st.sampled_from([float(t[-1]), float(t[t.size // 2])])))
    ideal = Y[0][::-1].copy()  # shared ideal response
    per_run = Y[::-1] + 0.5  # one ideal per run
    window = {"t_start": lo, "t_end": hi}
    inside = (t >= (-math.inf if lo is None else lo)) & (t <= (math.inf if hi is None else hi))
    if not inside.any():
        with pytest.raises(ValueError, match="no samples"):
            ms.ideal_difference_rows(t, Y, ideal, **window)
        with pytest.raises(ValueError, match="no samples"):
            ms.ideal_difference(t, Y[0], ideal, **window)
        return
    for yi, rows in ((ideal, [ideal] * len(Y)), (per_run, per_run)):
        max_d, rms_d = ms.ideal_difference_rows(t, Y, yi, **window)
        ref = [ms.ideal_difference(t, y, r, **window) for y, r in zip(Y, rows, strict=True)]
        assert _same(max_d, [m for m, _ in ref]) and _same(rms_d, [r for _, r in ref])


@EXAMPLES
@given(voltage_batches())
def test_voltage_rows_equal_scalar(case):
    t, U, limits = case
    assert _same(ms.peak_abs_rows(U), [ms.peak_abs(u) for u in U])
    got = ms.time_in_saturation_rows(t, U, limit=limits)
    assert _same(
        got, [ms.time_in_saturation(t, u, limit=lim) for u, lim in zip(U, limits, strict=True)]
    )
    common = ms.time_in_saturation_rows(t, U, limit=12.0, tol=0.0)
    assert _same(common, [ms.time_in_saturation(t, u, limit=12.0, tol=0.0) for u in U])
    if t.size >= 2:
        got = ms.saturated_fraction_rows(t, U, limit=limits)
        ref = [ms.saturated_fraction(t, u, limit=lim) for u, lim in zip(U, limits, strict=True)]
        # in [0, 1] up to the rounding of the sum of the intervals (scalar and batch alike)
        assert _same(got, ref) and np.all((got >= 0.0) & (got <= 1.0 + 1e-12))


# --------------------------------------------------------------------------- unchanged scalars
def _settling_before(t, y, *, t_step, initial, final, band):
    """The scalar settling time as computed before the batch forms (reference)."""
    y1 = final
    tol = band * abs(final - initial)
    i0 = max(int(np.searchsorted(t, t_step, side="right")) - 1, 0)
    tw, yw = t[i0:], y[i0:]
    outside = np.abs(yw - y1) > tol
    if outside[-1]:
        return math.inf
    if not outside.any():
        return 0.0
    k = int(np.flatnonzero(outside)[-1])
    edge = y1 + math.copysign(tol, yw[k] - y1)
    t_cross = tw[k] + (tw[k + 1] - tw[k]) * (edge - yw[k]) / (yw[k + 1] - yw[k])
    return max(float(t_cross) - t_step, 0.0)


@EXAMPLES
@given(step_batches())
def test_scalar_step_measures_keep_their_arithmetic(case):
    t, Y, t_step, initial, final, band = case
    step = {"t_step": t_step, "initial": initial, "final": final}
    for y in Y:
        assert ms.settling_time(t, y, band=band, **step) == _settling_before(
            t, y, band=band, **step
        )
        sign = math.copysign(1.0, final - initial)
        before = max(float(np.max(sign * (y[t >= t_step] - final))), 0.0) / abs(final - initial)
        assert ms.overshoot(t, y, **step) == before
        d = y - Y[0][::-1]
        rms = d[0] * d[0] if t.size == 1 else np.trapezoid(d * d, t) / (t[-1] - t[0])
        assert ms.ideal_difference(t, y, Y[0][::-1]) == (np.max(np.abs(d)), math.sqrt(rms))


@EXAMPLES
@given(voltage_batches())
def test_scalar_voltage_measures_keep_their_arithmetic(case):
    t, U, limits = case
    for u, lim in zip(U, limits, strict=True):
        assert ms.peak_abs(u) == float(np.max(np.abs(u)))
        before = float(np.sum(np.diff(t)[np.abs(u[:-1]) >= lim - 1e-9]))
        assert ms.time_in_saturation(t, u, limit=lim) == before


# --------------------------------------------------------------------------- edge cases
def test_rows_edge_cases_named():
    t = np.arange(11) * 0.1
    settle_last = np.full(11, 1.5)
    settle_last[-1] = 1.0
    Y = np.array(
        [
            np.full(11, 1.0),  # constant at the target: settled from the step on
            np.full(11, 0.0),  # constant at the start value: never settles
            settle_last,  # enters the band between the last two samples
            1.0 - np.exp(-t / 0.1),  # first-order response
        ]
    )
    got = ms.settling_time_rows(t, Y, t_step=0.0, initial=0.0, final=1.0)
    assert got[0] == 0.0 and math.isinf(got[1]) and 0.9 < got[2] < 1.0
    assert _same(got, [ms.settling_time(t, y, t_step=0.0, initial=0.0, final=1.0) for y in Y])
    down = ms.settling_time_rows(t, 1.0 - Y, t_step=0.0, initial=1.0, final=0.0)  # step down
    ref = [ms.settling_time(t, 1.0 - y, t_step=0.0, initial=1.0, final=0.0) for y in Y]
    assert _same(down, ref) and np.allclose(down, got, rtol=1e-12)
    over = ms.overshoot_rows(t, 1.0 - Y, t_step=0.0, initial=1.0, final=0.0)
    assert over[0] == 0.0 and over[2] == pytest.approx(0.5)


def test_rows_accept_diverged_runs():
    """Non-finite samples (a diverged run) do not raise in the batch forms."""
    t = np.arange(5) * 0.1
    Y = np.array(
        [[0.0, 1.0, 1.0, 1.0, 1.0], [0.0, 1.0, np.nan, 1.0, 1.0], [0.0, 1.0, 1.0, 1.0, np.nan]]
    )
    got = ms.settling_time_rows(t, Y, t_step=0.0, initial=0.0, final=1.0)
    # a NaN sample counts as outside the band; the last exit through it has no time (NaN)
    assert got[0] == pytest.approx(0.095) and math.isnan(got[1]) and math.isinf(got[2])
    assert np.isnan(ms.overshoot_rows(t, Y, t_step=0.0, initial=0.0, final=1.0)[1:]).all()
    sat = ms.time_in_saturation_rows(t, np.array([[12.0] * 5, [12.0, np.nan, 0, 0, 0]]), limit=12.0)
    assert sat[0] == pytest.approx(0.4) and sat[1] == 0.0


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (
            lambda t, Y: ms.settling_time_rows(t, Y[:, :-1], t_step=0, initial=0, final=1),
            "Y must have shape",
        ),
        (lambda t, Y: ms.settling_time_rows(t, Y, t_step=0, initial=1, final=1), "zero step"),
        (lambda t, Y: ms.settling_time_rows(t, Y, t_step=9, initial=0, final=1), "t_step is"),
        (lambda t, Y: ms.settling_time_rows(t, Y, t_step=0, initial=0, final=1, band=1.0), "band"),
        (
            lambda t, Y: ms.settling_time_rows(t[::-1], Y, t_step=0, initial=0, final=1),
            "t must be strictly increasing",
        ),
        (
            lambda t, Y: ms.overshoot_rows(t, Y[0, :0], t_step=0, initial=0, final=1),
            "Y must have shape",
        ),
        (lambda t, Y: ms.ideal_difference_rows(t, Y, Y[:1]), "y_ideal has 1 rows"),
        (lambda t, Y: ms.ideal_difference_rows(t, Y, Y[0], t_start=5.0), "no samples"),
        (lambda t, Y: ms.time_in_saturation_rows(t, Y, limit=[1.0]), "limit"),
        (lambda t, Y: ms.time_in_saturation_rows(t, Y, limit=0.0), "limit"),
        (lambda t, Y: ms.peak_abs_rows(np.zeros((2, 0))), "U must have shape"),
    ],
)
def test_rows_bad_input_names_it(call, name):
    t = np.arange(4) * 0.1
    Y = np.ones((2, 4))
    with pytest.raises(ValueError, match=name):
        call(t, Y)
