"""Input checks shared by the air-path modules (one place for every validation helper).

Each check turns a value into a float array (or float) and raises ``ValueError`` naming the
argument unless it is numeric, finite and in range; the scalar and array rules themselves
are :mod:`throttlelab._validate`'s (the only other throttlelab module imported).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import finite_array as _finite_array
from .._validate import in_band

__all__ = [
    "FloatArray",
    "finite_array",
    "gamma_value",
    "number",
    "positive_array",
    "table_array",
    "trace_input",
]

FloatArray = NDArray[np.float64]


def number(value: Any) -> str:
    """A number for an error message: ``1e+300``, ``0.5``, never a numpy repr."""
    try:
        return f"{float(value):.6g}"
    except (TypeError, ValueError, OverflowError):
        text = repr(value)
        return text if len(text) <= 40 else text[:37] + "..."


def finite_array(value: Any, name: str) -> FloatArray:
    """``value`` as a float array; ``ValueError`` naming ``name`` unless numeric and finite."""
    return _finite_array(value, name)


def positive_array(value: Any, name: str) -> FloatArray:
    """As :func:`finite_array`, and every element > 0."""
    return _finite_array(value, name, lo=0.0, lo_open=True)


def gamma_value(gamma: Any) -> float:
    """Validated ratio of specific heats (real, finite, > 1)."""
    return in_band(gamma, "gamma", lo=1.0, lo_open=True)


def table_array(value: Any, name: str) -> FloatArray:
    """``value`` as a copied 1-D float table of at least 2 finite entries, else ``ValueError``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D numeric table, got {value!r}") from exc
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(f"{name} must be a 1-D table with at least 2 entries, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values")
    return arr


def trace_input(value: Any, name: str, n: int) -> FloatArray:
    """``value`` as an array that is a scalar or has shape ``(n,)`` (a per-sample input)."""
    arr = np.asarray(value)
    if arr.ndim != 0 and arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have the trace's length {n}, got {arr.shape}")
    return arr
