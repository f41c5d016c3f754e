"""The raw log every reader returns, the reader protocol and the errors of field logs.

A field log (an MDF4 file of a vendor tool, a MATLAB file, a CAN trace, a CSV table) is
read into a :class:`RawLog`: its channels by name, each with its values, its unit as the
file states it and its own time base (the master time of its channel group, the frames
of its CAN message, the time vector of its MATLAB struct). Nothing is resampled or
converted here: :mod:`.channels` maps a raw log onto a measurement. A name may appear in
several groups (two MDF channel groups, two CAN messages); :meth:`RawLog.find` then asks
for ``NAME@GROUP``. Errors are :class:`LogError` with a message naming the file, the
channel and what was found. numpy and the standard library only.
"""

from __future__ import annotations

import difflib
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

__all__ = [
    "Channel",
    "LogError",
    "LogReader",
    "RawLog",
    "ReadOptions",
    "Unusable",
    "closest_names",
    "frozen_array",
    "time_problem",
]


class LogError(ValueError):
    """A log file is unreadable, or a channel of it cannot be used; names file and channel."""


def frozen_array(a: object) -> np.ndarray:
    """``a`` as a read-only float64 array."""
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


def time_problem(time_s: np.ndarray) -> str:
    """Why a time base is not strictly increasing ("" where it is).

    Parameters
    ----------
    time_s : ndarray, shape (K,)
        Sample instants [s] in the file's order.

    Returns
    -------
    str
        The first non-finite time, repeated time or time going back, with its sample
        number (from 1) and the count of such steps: ``"sample 101: time 0.099 s repeats
        the previous sample's (1 repeated)"``; "" for a strictly increasing
        base.
    """
    t = np.asarray(time_s, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        return f"sample {bad[0] + 1}: time {float(t[bad[0]])!r} is not finite"
    d = np.diff(t)
    steps = np.flatnonzero(d <= 0)
    if not steps.size:
        return ""
    k = int(steps[0]) + 1
    what = (
        "repeats the previous sample's"
        if d[k - 1] == 0
        else f"goes back from the previous sample's {float(t[k - 1])!r} s"
    )
    n_rep, n_back = int(np.sum(d == 0)), int(np.sum(d < 0))
    counts = ", ".join(
        x
        for x in (f"{n_rep} repeated" if n_rep else "", f"{n_back} going back" if n_back else "")
        if x
    )
    return f"sample {k + 1}: time {float(t[k])!r} s {what} ({counts})"


@dataclass(frozen=True)
class Channel:
    """One channel of a log on its own time base.

    Attributes
    ----------
    name : str
        The name in the file (a CAN signal's, an MDF channel's, a struct field's).
    values : ndarray, shape (K,)
        Samples as float64 (NaN where the file marks a sample invalid or left it empty).
    time_s : ndarray, shape (K,)
        Its time base [s], in the file's order (the readers do not sort it).
    unit : str
        The unit the file gives ("" where it gives none).
    group : str
        Where in the file: the MDF channel group's index, the CAN message's name, the
        MATLAB struct's path ("" where the file has one group).
    comment : str
        The file's description of the channel ("" where none).
    """

    name: str
    values: np.ndarray
    time_s: np.ndarray
    unit: str = ""
    group: str = ""
    comment: str = ""

    def __post_init__(self) -> None:
        v, t = frozen_array(self.values), frozen_array(self.time_s)
        if v.ndim != 1 or v.shape != t.shape:
            raise LogError(f"channel {self.name!r}: {v.size} samples, its time base {t.size}")
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "time_s", t)

    @property
    def qualified(self) -> str:
        """``NAME@GROUP`` (the name alone where the group is "")."""
        return f"{self.name}@{self.group}" if self.group else self.name

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.values.size)

    @property
    def time_problem(self) -> str:
        """Why its time base is not strictly increasing ("" where it is;
        :func:`time_problem`)."""
        return time_problem(self.time_s)

    @property
    def step_s(self) -> float:
        """Median sample interval [s] (NaN with fewer than two samples)."""
        return float(np.median(np.diff(self.time_s))) if self.time_s.size > 1 else float("nan")


@dataclass(frozen=True)
class Unusable:
    """A quantity of the file that is not a channel (listed and refused with the reason).

    Attributes
    ----------
    name, group : str
        As in :class:`Channel`.
    reason : str
        Why it cannot be used ("1001 samples, its time vector 'time' has 1000").
    """

    name: str
    group: str
    reason: str


@dataclass(frozen=True)
class ReadOptions:
    """What a reader may need besides the file.

    Attributes
    ----------
    dbc : Path, optional
        The DBC a CAN trace is decoded with.
    time : str, optional
        Name of the time vector (MATLAB, CSV) where it is not ``time_s``, ``time`` or ``t``.
    time_unit : str, optional
        Its unit where the file does not give one (default s).
    names : collection of str, optional
        Read only these channels' samples (readers that can skip others do); the names of
        all channels are listed all the same.
    """

    dbc: Path | None = None
    time: str | None = None
    time_unit: str | None = None
    names: Collection[str] | None = None


@dataclass(frozen=True)
class RawLog:
    """The channels of a log file, each on its own time base, with their units.

    Attributes
    ----------
    path : str
        The file (in messages).
    kind : str
        The format read ("MDF4", "MATLAB v5", "MATLAB v7.3", "CSV", "Parquet", "ASC", "BLF").
    channels : tuple of Channel
        The channels read (with ``ReadOptions.names``, only those).
    meta : dict of str to str
        The file's metadata (MDF header entries, CSV ``key = value`` comments).
    complete : bool
        Whether the recording ran to its end (False for a log the rig marked incomplete).
    reason : str
        Why it did not.
    unusable : tuple of Unusable
        Quantities of the file that are not channels.
    available : tuple of (str, str)
        ``(name, group)`` of every channel of the file, read or not.
    """

    path: str
    kind: str
    channels: tuple[Channel, ...]
    meta: Mapping[str, str] = field(default_factory=dict)
    complete: bool = True
    reason: str = ""
    unusable: tuple[Unusable, ...] = ()
    available: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "unusable", tuple(self.unusable))
        object.__setattr__(self, "meta", {str(k): str(v) for k, v in self.meta.items()})
        listed = tuple(self.available) or tuple((c.name, c.group) for c in self.channels)
        object.__setattr__(self, "available", listed)

    def listing(self) -> list[dict[str, object]]:
        """Every channel as plain data: name, group, unit, samples, rate [Hz], first and
        last time [s], comment and ``time_problem`` (why its time base is not strictly
        increasing, "" where it is: such a channel is listed, never used); then every
        unusable quantity with its reason."""
        rows: list[dict[str, object]] = []
        for c in self.channels:
            step = c.step_s
            rows.append(
                {
                    "name": c.name,
                    "group": c.group,
                    "unit": c.unit,
                    "samples": c.n_samples,
                    "rate_hz": 1.0 / step if step > 0 else None,
                    "start_s": float(c.time_s[0]) if c.n_samples else None,
                    "end_s": float(c.time_s[-1]) if c.n_samples else None,
                    "comment": c.comment,
                    "time_problem": c.time_problem,
                }
            )
        rows += [{"name": u.name, "group": u.group, "unusable": u.reason} for u in self.unusable]
        return rows

    def names(self) -> list[str]:
        """Names of every channel of the file (each once)."""
        return list(dict.fromkeys(n for n, _ in self.available))

    def find(self, name: str, *, role: str = "channel") -> Channel:
        """The channel ``name`` (or ``NAME@GROUP``), else a LogError saying what was found.

        Parameters
        ----------
        name : str
            The name asked for; ``NAME@GROUP`` picks one of several of that name.
        role : str, keyword-only
            What it is asked for as (``angle``, ``voltage``), named in the message.

        Raises
        ------
        LogError
            No such channel (the message lists the file's closest names), the name is in
            several groups (the message lists them as ``NAME@GROUP``), or the quantity is
            not a channel (the message gives the reason).
        """
        base, _, group = name.rpartition("@") if "@" in name else (name, "", None)
        hits = [c for c in self.channels if c.name == base and group in (None, c.group)]
        if len(hits) == 1:
            return hits[0]
        where = f"{self.path}: {role}: channel {name!r}"
        if len(hits) > 1:
            groups = ", ".join(repr(c.group) for c in hits)
            options = " or ".join(c.qualified for c in hits)
            raise LogError(f"{where} is in {len(hits)} groups ({groups}); name one: {options}")
        bad = [u for u in self.unusable if u.name == base and group in (None, u.group)]
        if bad:
            raise LogError(f"{where} cannot be used: {bad[0].reason}")
        listed = [n for n, g in self.available if n == base and group in (None, g)]
        if listed:  # in the file, but not read (a reader given names= that did not hold it)
            raise LogError(f"{where} was not read")
        close = closest_names(base, self.names())
        hint = f"closest: {', '.join(close)}" if close else f"the file has {len(self.names())}"
        raise LogError(
            f"{where} not found ({hint}; throttlelab channels {self.path} lists them all)"
        )


def closest_names(name: str, names: Collection[str], n: int = 5) -> list[str]:
    """Up to ``n`` of ``names`` closest to ``name`` (difflib), case ignored, best first."""
    lower = {s.lower(): s for s in names}
    found = difflib.get_close_matches(name.lower(), list(lower), n=n, cutoff=0.5)
    contains = [s for k, s in lower.items() if name.lower() in k and k not in found]
    return list(dict.fromkeys([lower[k] for k in found] + contains))[:n]


class LogReader(Protocol):
    """A reader of one log format: the file and the options in, a :class:`RawLog` out.

    Every reader raises :class:`LogError` naming the file and the problem for a file it
    cannot read (missing, truncated, damaged, without a time base), never another kind.
    """

    def __call__(self, path: Path, options: ReadOptions) -> RawLog:
        """Read ``path``."""
        ...
