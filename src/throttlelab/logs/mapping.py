"""A raw log through a channel map: SI quantities on one grid, in segments between gaps.

:func:`map_log` finds each channel the map names (:meth:`RawLog.find`: missing,
ambiguous or unusable channels are errors naming the file, the channel and what was
found), converts it to the SI unit of its role (:mod:`.units`; the map's unit overrides
the file's, ``scale`` and ``offset`` apply after), forms the voltage as duty x battery
where the map gives those, and puts every channel onto the fastest one's grid split at
gaps (:mod:`.resample`). :func:`read_mapped` reads a file (:func:`.read.read_log`) and
maps it. numpy only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .base import Channel, LogError, RawLog, ReadOptions, frozen_array
from .channels import DEFAULT_MAP, ROLES, ChannelMap, ChannelSpec
from .resample import check_time, make_grid, on_grid
from .units import DIMENSIONS, parse_unit, to_si

__all__ = ["MappedLog", "Segment", "map_log", "read_mapped"]

#: The measurement's quantities by role.
QUANTITIES = {
    "angle": "angle_rad",
    "voltage": "voltage_V",
    "current": "current_A",
    "reference": "reference_rad",
}


@dataclass(frozen=True)
class Segment:
    """A run of a mapped log between gaps, on the grid.

    Attributes
    ----------
    time_s : ndarray, shape (K,)
        Grid instants [s].
    quantities : dict of str to ndarray, shape (K,)
        ``angle_rad``, ``voltage_V`` and, where mapped, ``current_A`` and
        ``reference_rad`` (SI units).
    first : int
        Index of its first sample in the grid channel (from 0), for messages.
    """

    time_s: np.ndarray
    quantities: Mapping[str, np.ndarray]
    first: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", frozen_array(self.time_s))
        object.__setattr__(
            self, "quantities", {k: frozen_array(v) for k, v in self.quantities.items()}
        )


@dataclass(frozen=True)
class MappedLog:
    """A log mapped onto a measurement's quantities.

    Attributes
    ----------
    path, kind : str
        The file and its format.
    segments : tuple of Segment
        The runs between gaps, in time order.
    sources : dict of str to str
        Each role's channel as used: ``"ThrPos@0 [deg]"``.
    grid : str
        The channel whose time base is the grid, and its rate.
    resampled : tuple of str
        The channels interpolated onto the grid, with their rates.
    notes : tuple of str
        What was assumed (a channel without a unit taken as SI).
    gaps : tuple of (float, float)
        The time spans [s] left out between segments.
    meta : dict of str to str
        The file's metadata.
    complete : bool
        Whether the recording ran to its end.
    reason : str
        Why it did not.
    """

    path: str
    kind: str
    segments: tuple[Segment, ...]
    sources: Mapping[str, str]
    grid: str
    resampled: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    gaps: tuple[tuple[float, float], ...] = ()
    meta: Mapping[str, str] = field(default_factory=dict)
    complete: bool = True
    reason: str = ""

    def summary(self) -> dict[str, object]:
        """What the mapping did, as plain data (for ``--json`` and the meta)."""
        return {
            "file": self.path,
            "format": self.kind,
            "channels": dict(self.sources),
            "grid": self.grid,
            "resampled": list(self.resampled),
            "segments": [
                [float(s.time_s[0]), float(s.time_s[-1]), s.time_s.size] for s in self.segments
            ],
            "gaps": [list(g) for g in self.gaps],
            "notes": list(self.notes),
        }


def _rate(step: float) -> str:
    return f"{1.0 / step:.4g} Hz" if step > 0 else "?"


def _convert(log: RawLog, ch: Channel, spec: ChannelSpec) -> tuple[np.ndarray, str, str]:
    """The channel's values in its role's SI unit; the unit used and a note."""
    dimension = ROLES[spec.role]
    unit = spec.unit if spec.unit is not None else ch.unit
    where = f"{log.path}: {spec.role}: channel {ch.qualified!r} [{unit}]"
    try:
        known = parse_unit(unit)
    except LogError:
        if not spec.linear:
            raise LogError(
                f"{where}: unknown unit {unit!r}; give the unit "
                f"({spec.role}={ch.name}[deg]) or a scale in a map"
            ) from None
        known = None
    if spec.linear and (known is None or known.dimension != dimension):
        values, note = ch.values, f"{unit or 'no unit'} x scale"  # a convention: % of opening
    elif known is not None and known.dimension == "ratio" and dimension == "angle":
        raise LogError(
            f"{where}: an angle in {unit!r} needs scale and offset in a map "
            "(angle_rad = offset + scale x value), e.g. 0 % = closed at 1.57 rad: "
            "scale = -0.0157, offset = 1.57"
        )
    else:
        try:
            values, note = to_si(ch.values, unit, dimension)
        except LogError as exc:
            raise LogError(f"{where}: {exc}") from None
    if dimension == "ratio" and note and np.nanmax(np.abs(values), initial=0.0) > 1.5:
        peak = float(np.nanmax(np.abs(values)))
        raise LogError(
            f"{where}: no unit and values up to {peak:g}: a duty cycle in %? "
            f"give the unit: {spec.role}={ch.name}[%]"
        )
    if spec.linear:
        values = (spec.offset or 0.0) + (1.0 if spec.scale is None else spec.scale) * values
    return np.asarray(values, dtype=np.float64), unit, note and f"{ch.qualified}: {note}"


def map_log(log: RawLog, cmap: ChannelMap | None = None) -> MappedLog:
    """Map ``log`` with ``cmap`` (default :data:`~.channels.DEFAULT_MAP`).

    Raises
    ------
    LogError
        A channel is missing, ambiguous, unusable or in a unit that cannot be converted;
        a time base does not increase; no grid instant is covered by every channel.
    """
    cmap = cmap or DEFAULT_MAP
    roles = [r for r in ROLES if r in cmap.specs and r != "time"]
    found: dict[str, tuple[Channel, np.ndarray]] = {}
    sources: dict[str, str] = {}
    notes: list[str] = []
    for role in roles:
        spec = cmap.specs[role]
        try:
            ch = log.find(spec.name, role=role)
        except LogError:
            if spec.optional:
                continue
            raise
        values, unit, note = _convert(log, ch, spec)
        check_time(ch.time_s, f"{log.path}: {role}: channel {ch.qualified!r}")
        found[role] = (ch, values)
        sources[role] = f"{ch.qualified} [{unit}]" + (" (scaled)" if spec.linear else "")
        if note:
            notes.append(note)
    times = [found[r][0].time_s for r in found]
    grid = make_grid(times)
    order = list(found)
    source = found[order[grid.source]][0]
    resampled = []
    on: dict[str, np.ndarray] = {}
    for role, (ch, values) in found.items():
        on[role], moved = on_grid(grid.time_s, ch.time_s, values)
        if moved:
            resampled.append(f"{role} ({ch.qualified}, {_rate(ch.step_s)})")
    if "duty" in on:
        on["voltage"] = on.pop("duty") * on.pop("battery")
    if not grid.segments:
        spans = ", ".join(
            f"{r} {found[r][0].time_s[0]:.6g}..{found[r][0].time_s[-1]:.6g} s" for r in found
        )
        raise LogError(f"{log.path}: the mapped channels have no time in common ({spans})")
    t = grid.time_s
    segments = tuple(
        Segment(time_s=t[a:b], quantities={QUANTITIES[r]: v[a:b] for r, v in on.items()}, first=a)
        for a, b in grid.segments
    )
    gaps = tuple(
        (float(t[b - 1]), float(t[c]))
        for (_, b), (c, _) in zip(grid.segments, grid.segments[1:], strict=False)
    )
    return MappedLog(
        path=log.path,
        kind=log.kind,
        segments=segments,
        sources=sources,
        grid=f"{source.qualified} ({_rate(source.step_s)})",
        resampled=tuple(resampled),
        notes=tuple(notes),
        gaps=gaps,
        meta=log.meta,
        complete=log.complete,
        reason=log.reason,
    )


def read_mapped(
    path: str | Path, cmap: ChannelMap | None = None, *, dbc: str | Path | None = None
) -> MappedLog:
    """Read ``path`` (any format of :func:`.read.read_log`) and map it with ``cmap``.

    Raises
    ------
    LogError
        As the reader and :func:`map_log`.
    """
    from .read import read_log

    cmap = cmap or DEFAULT_MAP
    time = cmap.specs.get("time")
    options = ReadOptions(
        dbc=Path(dbc) if dbc is not None else None,
        time=time.name if time else None,
        time_unit=time.unit if time else None,
        names=cmap.names(),
    )
    unit = parse_unit(time.unit) if time is not None and time.unit is not None else None
    if time is not None and unit is not None:
        if unit.dimension != "time":
            raise LogError(
                f"{time.source}: time: unit {time.unit!r} is not a time "
                f"({DIMENSIONS['time']}, ms, us)"
            )
    return map_log(read_log(path, options), cmap)
