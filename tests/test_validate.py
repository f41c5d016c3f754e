"""throttlelab._validate: each check against its rule, written out here on edge values."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from throttlelab import _validate as v


class FieldError(ValueError):
    """A caller's own error class: the checks must raise it, not ValueError."""


class OtherError(Exception):
    """Not a ValueError at all."""


#: (value, what it is as a number: None when it is not a real number)
EDGES = [
    (0, 0.0), (1, 1.0), (-1, -1.0), (0.0, 0.0), (-0.0, 0.0), (0.5, 0.5), (1.0, 1.0),
    (2.5, 2.5), (-2.5, -2.5), (1e-300, 1e-300), (-1e-300, -1e-300), (1e308, 1e308),
    (math.nan, None), (math.inf, None), (-math.inf, None),
    (True, None), (False, None), (np.True_, None), (np.False_, None),
    (np.float64(0.25), 0.25), (np.float32(0.5), 0.5), (np.int64(3), 3.0), (np.uint8(0), 0.0),
    (np.float64("nan"), None), (np.array(0.75), 0.75), (np.array(-1), -1.0),
    (np.array(np.inf), None), (np.array([1.0]), None), (np.array([]), None),
    ("1.5", None), ("nan", None), (None, None), (1 + 0j, None), ([1.0], None),
    (10**400, None), (-(10**400), None), (Fraction(1, 2), 0.5),
]  # fmt: skip
IDS = [repr(x) for x, _ in EDGES]


def _expect(call, value, number, accept):
    """``call(value)`` returns ``number`` when ``accept(number)``, else raises FieldError."""
    if number is not None and accept(number):
        got = call(value)
        assert type(got) is float and got == number
    else:
        with pytest.raises(FieldError, match=r"^speed_rad_s: must be a finite number"):
            call(value)


@pytest.mark.parametrize(("value", "number"), EDGES, ids=IDS)
def test_finite(value, number):
    _expect(lambda x: v.finite(x, "speed_rad_s", error=FieldError), value, number, lambda x: True)


@pytest.mark.parametrize(("value", "number"), EDGES, ids=IDS)
def test_positive(value, number):
    _expect(
        lambda x: v.positive(x, "speed_rad_s", error=FieldError), value, number, lambda x: x > 0
    )


@pytest.mark.parametrize(("value", "number"), EDGES, ids=IDS)
def test_non_negative(value, number):
    _expect(
        lambda x: v.non_negative(x, "speed_rad_s", error=FieldError),
        value,
        number,
        lambda x: x >= 0,
    )


BANDS = [  # (lo, hi, lo_open, hi_open, rule)
    (0.0, 1.0, False, False, lambda x: 0 <= x <= 1),
    (0.0, 1.0, True, False, lambda x: 0 < x <= 1),
    (0.0, 1.0, False, True, lambda x: 0 <= x < 1),
    (0.0, 1.0, True, True, lambda x: 0 < x < 1),
    (-1.0, 0.5, True, False, lambda x: -1 < x <= 0.5),
    (1.0, math.inf, True, False, lambda x: x > 1),
    (-math.inf, 0.0, False, True, lambda x: x < 0),
    (-math.inf, math.inf, False, False, lambda x: True),
]


@pytest.mark.parametrize(("lo", "hi", "lo_open", "hi_open", "rule"), BANDS)
@pytest.mark.parametrize(("value", "number"), EDGES, ids=IDS)
def test_in_band(value, number, lo, hi, lo_open, hi_open, rule):
    def call(x):
        return v.in_band(
            x, "speed_rad_s", lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, error=FieldError
        )

    _expect(call, value, number, rule)


def test_in_band_bounds_exactly_and_next_to_them():
    for lo_open in (False, True):
        for hi_open in (False, True):

            def f(x, lo_open=lo_open, hi_open=hi_open):
                return v.in_band(x, "x", lo=0.2, hi=0.7, lo_open=lo_open, hi_open=hi_open)

            cases = (
                (0.2, not lo_open),
                (0.7, not hi_open),
                (math.nextafter(0.2, 0), False),
                (math.nextafter(0.7, 1), False),
                (math.nextafter(0.2, 1), True),
                (math.nextafter(0.7, 0), True),
            )
            for x, ok in cases:
                if ok:
                    assert f(x) == x
                else:
                    with pytest.raises(ValueError, match="^x: "):
                        f(x)


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"lo": 0.0, "lo_open": True}, "a finite number > 0"),
        ({"lo": 1.0}, "a finite number >= 1"),
        ({"hi": -8.0, "hi_open": True}, "a finite number < -8"),
        ({"hi": -7.5}, "a finite number <= -7.5"),
        ({"lo": 0.0, "hi": 1.0, "lo_open": True}, "a finite number in (0, 1]"),
        ({"lo": 0.0, "hi": 1.0, "hi_open": True}, "a finite number in [0, 1)"),
        ({"lo": 0.5, "hi": 4.0}, "a finite number in [0.5, 4]"),
    ],
)
def test_in_band_message_names_field_rule_and_value(kwargs, text):
    with pytest.raises(ValueError) as err:
        v.in_band(-7, "gain_V", **kwargs)
    assert str(err.value) == f"gain_V: must be {text}, got -7"


def test_messages_as_the_package_words_them():
    with pytest.raises(ValueError) as err:
        v.positive(-1, "settling_time_s")
    assert str(err.value) == "settling_time_s: must be a finite number > 0, got -1"
    with pytest.raises(ValueError) as err:
        v.non_negative(np.float64(-0.5), "sigma")
    assert str(err.value) == "sigma: must be a finite number >= 0, got -0.5"
    with pytest.raises(ValueError) as err:
        v.finite(math.nan, "value")
    assert str(err.value) == "value: must be a finite number, got nan"
    with pytest.raises(ValueError) as err:
        v.count(0, "n", minimum=1)
    assert str(err.value) == "n: must be an integer >= 1, got 0"
    with pytest.raises(ValueError) as err:  # a 401-digit integer is cut, its length given
        v.finite(10**400, "Ra")
    assert (
        str(err.value)
        == "Ra: must be a finite number, got 10000000000000000000...00000000 (401 characters)"
    )  # noqa: E501


COUNT_EDGES = [
    (0, 0), (1, 1), (2, 2), (-1, -1), (10**30, 10**30), (np.int64(5), 5), (np.uint16(7), 7),
    (np.int32(-3), -3), (np.array(4), 4), (np.array(4.0), None), (np.array([4]), None),
    (True, None), (False, None), (np.True_, None), (3.0, None), (np.float64(2.0), None),
    (2.5, None), (math.nan, None), (math.inf, None), ("3", None), (None, None), (-0.0, None),
]  # fmt: skip


@pytest.mark.parametrize("minimum", [0, 1, 10])
@pytest.mark.parametrize(("value", "integer"), COUNT_EDGES, ids=[repr(x) for x, _ in COUNT_EDGES])
def test_count(value, integer, minimum):
    if integer is not None and integer >= minimum:
        got = v.count(value, "runs", minimum=minimum, error=FieldError)
        assert type(got) is int and got == integer
    else:
        with pytest.raises(FieldError, match=rf"^runs: must be an integer >= {minimum}, got "):
            v.count(value, "runs", minimum=minimum, error=FieldError)


def test_the_callers_error_class_is_raised_whatever_it_is():
    for check in (v.finite, v.positive, v.non_negative, v.in_band, v.count, v.finite_array):
        with pytest.raises(OtherError, match="^w: "):
            check(math.nan, "w", error=OtherError)
        with pytest.raises(ValueError, match="^w: "):  # the default
            check(math.nan, "w")


@pytest.mark.parametrize(
    ("x", "kwargs", "ok"),
    [
        ([1.0, 2.0], {}, True),
        ([], {}, True),
        ([], {"nonempty": True}, False),
        (np.zeros((2, 0)), {"ndim": 2}, True),
        (np.zeros((2, 0)), {"ndim": 2, "nonempty": True}, False),
        (3.0, {}, True),
        (3.0, {"ndim": 1}, False),
        (np.array(3.0), {"ndim": 0}, True),
        ([1.0, math.nan], {}, False),
        ([1.0, -math.inf], {}, False),
        ([[1.0, 2.0], [3.0, math.inf]], {"ndim": 2}, False),
        ([[1.0, 2.0], [3.0, 4.0]], {"ndim": 1}, False),
        ([[1.0, 2.0], [3.0, 4.0]], {"shape": (2, 2)}, True),
        ([[1.0, 2.0], [3.0, 4.0]], {"shape": (None, 2)}, True),
        ([[1.0, 2.0], [3.0, 4.0]], {"shape": (2, None)}, True),
        ([[1.0, 2.0], [3.0, 4.0]], {"shape": (None, 3)}, False),
        ([[1.0, 2.0], [3.0, 4.0]], {"shape": (4,)}, False),
        ([1.0, 2.0, 3.0], {"shape": (3,)}, True),
        ([True, False], {}, True),  # numpy reads bools as 1.0 and 0.0 in an array
        ([1, 2], {}, True),
        ([1 + 1j], {}, False),
        (np.array([1.0 + 0j]), {}, False),  # complex, even with no imaginary part
        (["a"], {}, False),
        ([[1.0], [2.0, 3.0]], {}, False),  # ragged
    ],
)
def test_finite_array(x, kwargs, ok):
    if ok:
        got = v.finite_array(x, "angles_rad", error=FieldError, **kwargs)
        want = np.array(x, dtype=float)
        assert got.dtype == np.float64 and got.shape == want.shape
        assert np.array_equal(got, want)
    else:
        with pytest.raises(FieldError, match="^angles_rad: must "):
            v.finite_array(x, "angles_rad", error=FieldError, **kwargs)


def test_finite_array_messages_give_the_shape_and_first_bad_sample():
    with pytest.raises(ValueError) as err:
        v.finite_array([[0.0, 1.0], [math.nan, math.nan]], "Y", ndim=2)
    assert str(err.value) == (
        "Y: must be finite, got 2 non-finite value(s), the first at index (1, 0)"
    )
    with pytest.raises(ValueError) as err:
        v.finite_array(np.zeros((3, 2)), "Y", shape=(None, 5))
    assert str(err.value) == "Y: must have shape (N, 5), got shape (3, 2)"
    with pytest.raises(ValueError) as err:
        v.finite_array(np.zeros(3), "y", shape=(4,))
    assert str(err.value) == "y: must have shape (4,), got shape (3,)"
    with pytest.raises(ValueError) as err:
        v.finite_array(np.zeros(3), "Y", ndim=2)
    assert str(err.value) == "Y: must be a 2-D array, got shape (3,)"


def test_show_reads_numpy_scalars_as_numbers():
    assert v.show(np.float64(0.1)) == "0.1"
    assert v.show(np.int64(-4)) == "-4"
    assert v.show(np.array(2.5)) == "2.5"
    assert (
        v.show("x" * 100)
        == repr("x" * 100)[:20] + "..." + repr("x" * 100)[-8:] + " (102 characters)"
    )  # noqa: E501
    assert v.show(True) == "True" and v.show(np.True_) == "np.True_"


@pytest.mark.parametrize(("lo", "hi", "lo_open", "hi_open", "rule"), BANDS)
def test_finite_array_band_every_element(lo, hi, lo_open, hi_open, rule):
    values = [x for x, n in EDGES if n is not None and not isinstance(x, Fraction)]
    numbers = [float(x) for x in values]
    for k in range(len(numbers)):
        arr = np.array(numbers[: k + 1])
        ok = all(rule(x) for x in arr)
        kwargs = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}
        if ok:
            assert np.array_equal(v.finite_array(arr, "a", error=FieldError, **kwargs), arr)
        else:
            first = next(i for i, x in enumerate(arr) if not rule(x))
            with pytest.raises(
                FieldError, match=rf"^a: every element must be .* at index \({first},\)$"
            ):  # noqa: E501
                v.finite_array(arr, "a", error=FieldError, **kwargs)


def test_finite_array_band_message():
    with pytest.raises(ValueError) as err:
        v.finite_array([[1.0, 2.0], [0.0, 3.0]], "factors", lo=0.0, lo_open=True)
    assert (
        str(err.value)
        == "factors: every element must be a finite number > 0, got 0.0 at index (1, 0)"
    )  # noqa: E501
    assert v.finite_array(np.array(0.0), "x", lo=0.0).shape == ()
    with pytest.raises(
        ValueError, match=r"^x: every element must be a finite number > 0, got 0.0 at index \(\)$"
    ):  # noqa: E501
        v.finite_array(np.array(0.0), "x", lo=0.0, lo_open=True)
