"""Argument checks shared by the package: each names the argument and raises the caller's class.

Every check takes the value, the name of the argument (or field) it came from, and the
exception class to raise (``error``, keyword-only, :class:`ValueError` by default), so that a
caller keeps its own error type (``DesignError``, ``ParameterError``, ``SimulationError``...).
Messages put the name first::

    settling_time_s: must be a finite number > 0, got -1

The scalar rules, the same for every check:

- a number is an ``int``, ``float`` or numpy integer/floating scalar, or a 0-d array of one;
  ``bool`` (and ``numpy.bool_``), strings, complex numbers and arrays with elements are not;
- the number checks return a ``float``; :func:`count` returns an ``int`` and takes integers
  only (``3.0`` is not a count);
- ``-0.0`` is ``0``: not positive, but non-negative and inside a band closed at 0.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "count",
    "finite",
    "finite_array",
    "in_band",
    "non_negative",
    "positive",
    "show",
]


def show(value: Any) -> str:
    """``repr`` of ``value`` for a message, numpy scalars as plain numbers, cut to 40 characters.

    A 400-digit integer or a long string reads as its head and tail and its length.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, np.floating | float) and not isinstance(value, bool):
        text = repr(float(value))
    elif isinstance(value, np.integer):
        text = repr(int(value))
    else:
        text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def _scalar(value: Any) -> Any:
    """A 0-d array as its element; anything else unchanged."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value[()]
    return value


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _real(value: Any, name: str, rule: str, error: type[Exception]) -> float:
    """``value`` as a finite float, or ``error`` saying it must be ``rule``."""
    v = _scalar(value)
    if _is_real(v):
        try:
            x = float(v)
        except OverflowError:  # an int beyond the float range
            x = math.nan
        if math.isfinite(x):
            return x
    raise error(f"{name}: must be {rule}, got {show(value)}")


def _bound(x: float) -> str:
    return f"{x:g}"


def finite(value: Any, name: str, *, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float.

    Parameters
    ----------
    value : number
        The value to check (any unit).
    name : str
        The argument or field it came from, first in the message.
    error : type of Exception, optional
        Raised when the check fails; :class:`ValueError` by default.

    Returns
    -------
    float
        ``value`` as a float, in the unit of ``value``.
    """
    return _real(value, name, "a finite number", error)


def positive(value: Any, name: str, *, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float ``> 0`` (``-0.0`` fails); parameters as :func:`finite`."""
    return in_band(value, name, lo=0.0, lo_open=True, error=error)


def non_negative(value: Any, name: str, *, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float ``>= 0`` (``-0.0`` passes); parameters as :func:`finite`."""
    return in_band(value, name, lo=0.0, error=error)


def in_band(
    value: Any,
    name: str,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
    error: type[Exception] = ValueError,
) -> float:
    """``value`` as a finite float between ``lo`` and ``hi``.

    Parameters
    ----------
    value : number
        The value to check (any unit).
    name : str
        The argument or field it came from, first in the message.
    lo, hi : float, optional
        The bounds, in the unit of ``value``; an infinite bound is no bound.
    lo_open, hi_open : bool, optional
        Whether ``lo`` (``hi``) itself is excluded; closed by default.
    error : type of Exception, optional
        Raised when the check fails; :class:`ValueError` by default.

    Returns
    -------
    float
        ``value`` as a float.

    Notes
    -----
    The message reads ``must be a finite number > 0`` for one bound and
    ``must be a finite number in (0, 1]`` for two.
    """
    rule = _rule(lo, hi, lo_open, hi_open)
    x = _real(value, name, rule, error)
    if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise error(f"{name}: must be {rule}, got {show(value)}")
    return x


def _rule(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    """``a finite number > 0``, ``a finite number in (0, 1]``: the rule of a band."""
    if math.isinf(lo) and math.isinf(hi):
        return "a finite number"
    if math.isinf(hi):
        return f"a finite number {'>' if lo_open else '>='} {_bound(lo)}"
    if math.isinf(lo):
        return f"a finite number {'<' if hi_open else '<='} {_bound(hi)}"
    return (
        f"a finite number in {'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}"
        f"{')' if hi_open else ']'}"
    )


def count(value: Any, name: str, *, minimum: int = 0, error: type[Exception] = ValueError) -> int:
    """``value`` as an ``int >= minimum`` (a number of runs, a seed, an order).

    Parameters
    ----------
    value : int
        An ``int`` or numpy integer (or a 0-d integer array); not ``bool``, not ``3.0``.
    name : str
        The argument or field it came from, first in the message.
    minimum : int, optional
        The smallest value allowed; 0 by default.
    error : type of Exception, optional
        Raised when the check fails; :class:`ValueError` by default.

    Returns
    -------
    int
        ``value`` as a Python int.
    """
    v = _scalar(value)
    if isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_) and int(v) >= minimum:
        return int(v)
    raise error(f"{name}: must be an integer >= {minimum}, got {show(value)}")


def finite_array(
    x: npt.ArrayLike,
    name: str,
    *,
    ndim: int | None = None,
    shape: tuple[int | None, ...] | None = None,
    nonempty: bool = False,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
    error: type[Exception] = ValueError,
) -> np.ndarray:
    """``x`` as a float array of finite values, of the given dimensions, inside a band.

    Parameters
    ----------
    x : array_like
        Real numbers (any unit).
    name : str
        The argument or field it came from, first in the message.
    ndim : int, optional
        The number of dimensions required; None accepts any.
    shape : tuple of int or None, optional
        The shape required, None in a place accepting any length there (implies ``ndim``).
    nonempty : bool, optional
        Whether an array with no elements fails.
    lo, hi, lo_open, hi_open : optional
        A band every element must lie in, as for :func:`in_band`; none by default.
    error : type of Exception, optional
        Raised when the check fails; :class:`ValueError` by default.

    Returns
    -------
    numpy.ndarray
        A float array (a copy only when ``x`` was not one already).
    """
    try:
        if np.iscomplexobj(x):
            raise TypeError("complex")
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{name}: must be an array of finite numbers, got {show(x)}") from None
    if shape is not None:
        ndim = len(shape)
    if ndim is not None and a.ndim != ndim:
        raise error(f"{name}: must be a {ndim}-D array, got shape {a.shape}")
    if shape is not None and any(w not in (None, n) for w, n in zip(shape, a.shape, strict=True)):
        want = ", ".join("N" if w is None else str(w) for w in shape)
        want = f"({want},)" if len(shape) == 1 else f"({want})"
        raise error(f"{name}: must have shape {want}, got shape {a.shape}")
    if nonempty and a.size == 0:
        raise error(f"{name}: must not be empty, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise error(
            f"{name}: must be finite, got {int(bad.sum())} non-finite value(s), the first at "
            f"index {tuple(int(i) for i in np.argwhere(bad)[0])}"
        )
    out = (a < lo) | (a > hi)
    if lo_open:
        out |= a == lo
    if hi_open:
        out |= a == hi
    if np.any(out):
        first = tuple(int(i) for i in np.argwhere(out)[0])
        raise error(
            f"{name}: every element must be {_rule(lo, hi, lo_open, hi_open)}, got "
            f"{show(a[first])} at index {first}"
        )
    return a
