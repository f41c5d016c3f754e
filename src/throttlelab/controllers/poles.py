"""Explicit closed-loop poles of the pole-placement designs.

A pole-placement design (``lsf``, ``lsf-i``, ``obs-lsf-i``, ``obs1-lsf-i``, ``obrc``,
``poly``, ``poly-2nd``, ``poly-2nd-r16``: :func:`accepts_poles`) takes its pole set from
the settling time and the pole ratio, or, when
:attr:`DesignSpec.poles_rad_s <throttlelab.controllers.DesignSpec.poles_rad_s>` is given,
from that explicit set of continuous closed-loop poles [rad/s]. Each design maps the set to
the z-plane as ``z = exp(s h)`` exactly as it maps its own. The set it places (the one that
``poles_rad_s`` replaces) is in the design record, :func:`placed_poles`; passing it back as
``poles_rad_s`` gives the same gains.

The text form is the one ``--poles`` takes and the session file stores: comma-separated
numbers in Python's complex syntax, ``-60,-60,-60,-1200`` or ``-50+20j,-50-20j,-800``
(:func:`parse_poles`, :func:`format_poles`; the written form reads back exactly).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import DesignError, normalise_poles
from .catalog import CATALOG

if TYPE_CHECKING:
    from .base import ControllerDesign, DesignSpec

__all__ = [
    "accepts_poles",
    "format_pole",
    "format_poles",
    "parse_poles",
    "placed_poles",
    "pole_set",
]


def accepts_poles(controller_id: str) -> bool:
    """Whether controller ``controller_id`` takes explicit poles (``DesignSpec.poles_rad_s``).

    Raises
    ------
    KeyError
        An unknown id (the message lists the known ones).
    """
    try:
        return CATALOG[controller_id].accepts_poles
    except KeyError:
        raise KeyError(
            f"controller: unknown id {controller_id!r}; known: {', '.join(CATALOG)}"
        ) from None


def placed_poles(design: ControllerDesign) -> np.ndarray:
    """The continuous poles [rad/s] a design placed, in the design's order (complex).

    These are the poles ``DesignSpec.poles_rad_s`` replaces: for the observer designs the
    controller's only (the observer's follow ``observer_settling_time_s``), for ``lsf`` and
    ``lsf-i`` without the free pole of the speed estimate, for the reduced-model polynomial
    designs the designed set (the actual loop has one pole more).

    Raises
    ------
    DesignError
        ``design`` is of a controller that takes no explicit poles (named).
    """
    placed = design.record.placed_poles_rad_s
    if placed is None:
        raise DesignError(
            f"poles_rad_s: {design.id} does not place its closed-loop poles "
            "explicitly (it takes no pole set)"
        )
    return np.asarray(placed, dtype=complex).copy()


def pole_set(spec: DesignSpec, default: np.ndarray, controller_id: str) -> tuple[np.ndarray, bool]:
    """The poles a design places: ``spec.poles_rad_s`` if given, else ``default``.

    Parameters
    ----------
    spec : DesignSpec
        The specification.
    default : ndarray
        The design's own set [rad/s] (from the settling time and the pole ratio).
    controller_id : str
        Named in the message of a wrong count.

    Returns
    -------
    poles : ndarray
        Float when every pole is real (so an explicit real set computes exactly as the
        design's own), complex otherwise [rad/s].
    custom : bool
        Whether the set is the spec's.

    Raises
    ------
    DesignError
        ``poles_rad_s`` holds another number of poles than the design places
        ("lsf-i places 4 poles; poles_rad_s has 3"), or a pole with ``|Im s| >= pi / h``
        (its image ``exp(s h)`` would alias to a slower pole).
    """
    if spec.poles_rad_s is None:
        return np.asarray(default), False
    given = np.array(spec.poles_rad_s, dtype=complex)
    if given.size != len(default):
        raise DesignError(
            f"poles_rad_s: {controller_id} places {len(default)} poles; "
            f"poles_rad_s has {given.size}"
        )
    nyquist = np.pi / spec.sample_time_s
    fast = given[np.abs(given.imag) >= nyquist]
    if fast.size:
        raise DesignError(
            f"poles_rad_s: the pole {format_pole(fast[0])} rad/s oscillates at or "
            f"above the Nyquist rate pi/h = {nyquist:.6g} rad/s of sample_time_s "
            f"{spec.sample_time_s:g} s (its z-plane image exp(s h) would stand for "
            "a slower pole); keep |Im s| below pi/h"
        )
    return (given.real.copy() if np.all(given.imag == 0) else given), True


def parse_poles(text: str, *, name: str = "--poles") -> tuple[complex, ...]:
    """The poles of ``text`` (``"-60,-60,-60,-1200"``, ``"-50+20j,-50-20j,-800"``) [rad/s].

    Each item is read with Python's ``complex()``; the set is checked and normalised as
    :class:`~throttlelab.controllers.DesignSpec` does (finite, ``Re < 0``, conjugate pairs).

    Raises
    ------
    DesignError
        An item that is not a number, or a set the spec would refuse; the message names
        ``name`` and the item.
    """
    items = [t.strip() for t in str(text).split(",")]
    if not any(items):
        raise DesignError(f"{name}: no pole given; give P,P,... in rad/s (e.g. -60,-60,-60,-1200)")
    values = []
    for k, item in enumerate(items):
        try:
            values.append(complex(item.replace(" ", "")))
        except ValueError:
            raise DesignError(
                f"{name}: item {k + 1} {item!r} is not a number (use Python's "
                "complex syntax: -60 or -50+20j)"
            ) from None
    for k, c in enumerate(values):
        if not (np.isfinite(c.real) and np.isfinite(c.imag)):
            raise DesignError(f"{name}: item {k + 1} {items[k]!r} is not finite")
        if not c.real < 0:
            raise DesignError(
                f"{name}: item {k + 1} {items[k]!r} is not stable (Re s must be < 0 rad/s)"
            )
    return normalise_poles(values, name)


def format_pole(pole: complex) -> str:
    """One pole as text :func:`parse_poles` reads back exactly (``-60``, ``-50+20j``,
    ``-47.33+1.5j``: Python's shortest round-trip form, as ``repr(complex)`` writes it)."""
    c = complex(pole)
    if c.imag == 0:
        text = repr(float(c.real))
        return text.removesuffix(".0")
    return repr(c).strip("()")


def format_poles(poles) -> str:
    """A pole set as the ``--poles`` argument (``-60,-60,-60,-1200``)."""
    return ",".join(format_pole(p) for p in poles)
