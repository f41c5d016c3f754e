"""Fuzzing of the parameter and measurement loaders (issue #13).

Random corruptions of valid files (bytes deleted, inserted or replaced, a number swapped
for another token, lines duplicated, dropped or truncated) must give the loader's own
clear error (:class:`ParameterError`, :class:`MeasurementError`) or a valid load, never
another exception; and a load that succeeds must hold values the checks accept.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from throttlelab.identify.measurements import (
    ANGLE_RANGE_RAD,
    MeasurementError,
    load_measurement,
    load_measurements,
)
from throttlelab.params import ParameterError, check_params, default_params, load_params

VALID_TOML = default_params().to_toml().encode()
VALID_CSV = (
    "# bench = rig 1\ntime_s,voltage_V,current_A,angle_rad\n"
    + "".join(
        f"{k * 1e-3!r},{3.0 if (k // 20) % 2 else -1.0},{0.1 * (k % 7)},{0.2 + 0.002 * k}\n"
        for k in range(120)
    )
).encode()
NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")
TOKENS = [
    b"1" + b"0" * 400,
    b"-1",
    b"0",
    b"nan",
    b"inf",
    b"-inf",
    b"1e300",
    b"90",
    b'"x"',
    b"[1, 2]",
    b"{ a = 1 }",
    b"true",
    b"",
    b"\xff",
    b"\ufeff".decode().encode(),
    b"=",
    b"\x00",
    b"1e-300",
    b"9" * 30,
    b",",
    b"\n",
    b"#",
]


@st.composite
def corruptions(draw: st.DrawFn, valid: bytes) -> bytes:
    """``valid`` with one to three random edits."""
    data = valid
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "insert", "replace", "number", "lines"]))
        i = draw(st.integers(0, len(data)))
        if kind == "delete":
            data = data[:i] + data[i + draw(st.integers(1, 40)) :]
        elif kind == "insert":
            data = data[:i] + draw(st.binary(min_size=1, max_size=8)) + data[i:]
        elif kind == "replace":
            data = data[:i] + draw(st.sampled_from(TOKENS)) + data[i + 1 :]
        elif kind == "number":
            spans = [m.span() for m in NUMBER.finditer(data)]
            a, b = draw(st.sampled_from(spans))
            data = data[:a] + draw(st.sampled_from(TOKENS)) + data[b:]
        else:
            lines = data.split(b"\n")
            j = draw(st.integers(0, len(lines) - 1))
            op = draw(st.sampled_from(["dup", "drop", "cut"]))
            if op == "dup":
                lines.insert(j, lines[j])
            elif op == "drop":
                del lines[j]
            else:
                lines = lines[:j]
            data = b"\n".join(lines)
    return data


SETTINGS = settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@SETTINGS
@given(data=corruptions(VALID_TOML))
def test_parameter_loader_never_raises_anything_else(data: bytes, tmp_path_factory) -> None:
    path = tmp_path_factory.mktemp("fuzz", numbered=True) / "p.toml"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            params = load_params(path)
        except ParameterError as exc:
            message = str(exc)
            assert message.startswith(str(path)) and "\n" not in message.strip()
            assert "np.float64" not in message
            return
        check_params(params)  # a set that loads passes the plausibility checks again
    assert load_params_roundtrip(params, path) == params


def load_params_roundtrip(params, path):
    path.write_text(params.to_toml(), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_params(path)


@SETTINGS
@given(data=corruptions(VALID_CSV))
def test_measurement_loader_never_raises_anything_else(data: bytes, tmp_path_factory) -> None:
    path = tmp_path_factory.mktemp("fuzz", numbered=True) / "m.csv"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            m = load_measurements([path], supply_V=12.0)[0]
        except MeasurementError as exc:
            message = str(exc)
            assert message.startswith(str(path)) and "\n" not in message.strip()
            assert "np.float64" not in message
            return
    for a in (m.time_s, m.voltage_V, m.angle_rad):
        assert np.all(np.isfinite(a))
    assert np.all(np.diff(m.time_s) > 0) and m.n_samples >= 50
    lo, hi = ANGLE_RANGE_RAD
    assert lo <= m.angle_rad.min() and m.angle_rad.max() <= hi
    assert np.abs(m.voltage_V).max() <= 1.25 * 12.0
    assert math.isfinite(m.duration_s)


def test_the_valid_files_load(tmp_path) -> None:
    """The uncorrupted files (the fuzzers' starting points) load."""
    (tmp_path / "p.toml").write_bytes(VALID_TOML)
    (tmp_path / "m.csv").write_bytes(VALID_CSV)
    assert load_params(tmp_path / "p.toml") == default_params()
    assert load_measurement(tmp_path / "m.csv").n_samples == 120
    with pytest.raises(MeasurementError, match="given twice"):
        load_measurements([tmp_path / "m.csv", tmp_path / "m.csv"])
