"""Channel maps: which channel of a log is the angle, the voltage, the current.

A map names, for each quantity a measurement needs, the channel of the file that holds
it, optionally with the unit (where the file gives none, or a wrong one) and a linear
convention (``quantity = offset + scale x value``). On the command line::

    --channel angle=ThrPos[deg] --channel duty=PWM_Duty --channel battery=UBatt

and the same as a TOML file (``--map FILE``)::

    [channels]
    angle = { name = "ThrPos", unit = "%", scale = -0.0157, offset = 1.57 }
    duty = "PWM_Duty"
    battery = "UBatt"
    current = { name = "I_Motor", unit = "mA" }
    time = "t"

The keys are :data:`ROLES`: ``angle`` [rad], ``voltage`` [V] or ``duty`` (% or a fraction)
with ``battery`` [V] (voltage = duty x battery), ``current`` [A], ``reference`` [rad]
(the demanded angle of a closed loop) and ``time`` (the time vector of a MATLAB or CSV
file where it is not ``time``/``t``). A name ``NAME@GROUP`` picks one of several channels
of that name. ``--channel`` entries override the map file's. Standard library only.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from .._validate import finite
from .base import LogError
from .units import parse_unit, spellings

__all__ = [
    "DEFAULT_MAP",
    "ROLES",
    "ChannelMap",
    "ChannelSpec",
    "channel_map",
    "load_map",
    "parse_channel",
]

#: Map keys and the dimension of each.
ROLES: dict[str, str] = {
    "angle": "angle",
    "voltage": "voltage",
    "duty": "ratio",
    "battery": "voltage",
    "current": "current",
    "reference": "angle",
    "time": "time",
}
_SPEC = re.compile(r"^\s*([A-Za-z_]+)\s*=\s*(.*?)\s*(?:\[([^\[\]]*)\])?\s*$")


@dataclass(frozen=True)
class ChannelSpec:
    """One entry of a channel map.

    Attributes
    ----------
    role : str
        One of :data:`ROLES`.
    name : str
        The channel's name in the file (``NAME@GROUP`` for one of several).
    unit : str, optional
        Its unit, overriding the file's (None: the file's).
    scale, offset : float, optional
        ``quantity = offset + scale x value`` (value in the role's SI unit when the unit is
        one of its dimension, else as in the file); None: 1 and 0.
    source : str
        Where the entry was given (``--channel`` or the map file), for messages.
    optional : bool
        A channel the map may miss (the default map's current).
    """

    role: str
    name: str
    unit: str | None = None
    scale: float | None = None
    offset: float | None = None
    source: str = "--channel"
    optional: bool = False

    def __post_init__(self) -> None:
        where = f"{self.source}: {self.role}"
        if self.role not in ROLES:
            raise LogError(f"{self.source}: unknown key {self.role!r} (keys: {', '.join(ROLES)})")
        if not isinstance(self.name, str) or not self.name.strip():
            raise LogError(f"{where}: the channel name is empty")
        if self.unit is not None:
            if not isinstance(self.unit, str):
                raise LogError(f"{where}: unit: expected text, got {self.unit!r}")
            try:
                parse_unit(self.unit)
            except LogError:
                raise LogError(
                    f"{where}: unit {self.unit!r} is not known (known: {spellings()})"
                ) from None
        for attr in ("scale", "offset"):
            v = getattr(self, attr)
            if v is not None:
                finite(v, f"{where}: {attr}", error=LogError)
        if self.scale == 0:
            raise LogError(f"{where}: scale: must not be 0")
        if self.role == "time" and (self.scale is not None or self.offset is not None):
            raise LogError(f"{where}: scale and offset do not apply to the time")

    @property
    def linear(self) -> bool:
        """Whether a scale or an offset is given."""
        return self.scale is not None or self.offset is not None

    def describe(self) -> str:
        """The entry as the command line would give it (for messages and reports)."""
        text = self.name + (f"[{self.unit}]" if self.unit is not None else "")
        if self.linear:
            text += f" (x {self.scale if self.scale is not None else 1:g}"
            text += f" + {self.offset if self.offset is not None else 0:g})"
        return text


@dataclass(frozen=True)
class ChannelMap:
    """The entries of a channel map by role; checks that they make a measurement.

    Attributes
    ----------
    specs : dict of str to ChannelSpec
        One entry per role given.
    """

    specs: Mapping[str, ChannelSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        specs = dict(self.specs)
        object.__setattr__(self, "specs", specs)
        first = next(iter(specs.values()), None)
        where = first.source if first else "channel map"
        if "angle" not in specs:
            raise LogError(f"{where}: no angle channel (angle=NAME)")
        if "voltage" in specs and ("duty" in specs or "battery" in specs):
            raise LogError(
                f"{where}: voltage= and duty=/battery= both given; the voltage is "
                "either logged or duty x battery"
            )
        if ("duty" in specs) != ("battery" in specs):
            given, other = ("duty", "battery") if "duty" in specs else ("battery", "duty")
            raise LogError(
                f"{specs[given].source}: {given}= needs {other}= (voltage = duty x battery)"
            )
        if "voltage" not in specs and "duty" not in specs:
            raise LogError(
                f"{where}: no voltage channel (voltage=NAME, or duty=NAME and battery=NAME)"
            )

    def names(self) -> set[str]:
        """The channel names the map asks for (time included)."""
        return {s.name.rpartition("@")[0] if "@" in s.name else s.name for s in self.specs.values()}

    def describe(self) -> dict[str, str]:
        """Each role's entry as text."""
        return {role: spec.describe() for role, spec in self.specs.items()}


#: The map of a log with the measurement's own channel names (``angle_rad``, ...).
DEFAULT_MAP = ChannelMap({
    "angle": ChannelSpec("angle", "angle_rad", source="default map"),
    "voltage": ChannelSpec("voltage", "voltage_V", source="default map"),
    "current": ChannelSpec("current", "current_A", source="default map", optional=True),
})  # fmt: skip


def parse_channel(text: str, *, source: str = "--channel") -> ChannelSpec:
    """A ``ROLE=NAME`` or ``ROLE=NAME[UNIT]`` entry of the command line.

    Raises
    ------
    LogError
        Not of that form, an unknown role or unit (the message names ``source``).
    """
    m = _SPEC.match(text or "")
    if not m or not m.group(2):
        raise LogError(
            f"{source}: expected ROLE=NAME or ROLE=NAME[UNIT] (roles: "
            f"{', '.join(ROLES)}), got {text!r}"
        )
    role, name, unit = m.group(1).lower(), m.group(2), m.group(3)
    return ChannelSpec(role, name, unit=unit, source=f"{source} {text}")


def load_map(path: str | Path) -> dict[str, ChannelSpec]:
    """The entries of a TOML map file's ``[channels]`` table.

    Raises
    ------
    LogError
        The file is unreadable, not TOML, has no ``[channels]`` table or an empty one, or
        an entry is wrong (the message names the file and the key).
    """
    from ..fileio import InputFileError, read_input_text

    origin = str(path)
    try:
        text = read_input_text(path, what="channel map", expected="TOML")
        doc = tomllib.loads(text)
    except InputFileError as exc:
        raise LogError(str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise LogError(f"{origin}: not a valid TOML channel map ({exc})") from None
    table = doc.get("channels")
    if not isinstance(table, dict):
        raise LogError(
            f"{origin}: no [channels] table (keys angle, voltage or duty and "
            "battery, current, reference, time)"
        )
    if not table:
        raise LogError(
            f"{origin}: the [channels] table is empty (keys angle, voltage or duty "
            "and battery, current, reference, time)"
        )
    extra = sorted(set(doc) - {"channels"})
    if extra:
        raise LogError(f"{origin}: unknown table or key {extra[0]!r} (only [channels])")
    specs: dict[str, ChannelSpec] = {}
    for key, entry in table.items():
        where = f"{origin}: channels.{key}"
        if isinstance(entry, str):
            specs[key] = ChannelSpec(key, entry, source=origin)
            continue
        if not isinstance(entry, dict):
            raise LogError(
                f"{where}: expected a name or a table with name, unit, scale, offset, got {entry!r}"
            )
        unknown = sorted(set(entry) - {"name", "unit", "scale", "offset"})
        if unknown:
            raise LogError(f"{where}: unknown key {unknown[0]!r} (name, unit, scale, offset)")
        if "name" not in entry:
            raise LogError(f"{where}: no name")
        if not isinstance(entry["name"], str):
            raise LogError(f"{where}: name: expected text, got {entry['name']!r}")
        specs[key] = ChannelSpec(
            key,
            entry["name"],
            unit=entry.get("unit"),
            scale=entry.get("scale"),
            offset=entry.get("offset"),
            source=origin,
        )
    return specs


def channel_map(
    map_file: str | Path | None = None, channels: Iterable[str] = ()
) -> ChannelMap | None:
    """The map of ``--map FILE`` and ``--channel`` entries (these win); None if neither.

    A ``--channel`` entry replaces the map file's entry of its role, keeping the file's
    scale and offset when it names the same channel; ``voltage`` replaces the file's
    ``duty`` and ``battery`` and the other way round.

    Raises
    ------
    LogError
        As :func:`load_map` and :func:`parse_channel`; a role given twice on the command
        line; an incomplete map (no angle, no voltage, duty without battery).
    """
    specs = load_map(map_file) if map_file is not None else {}
    given: set[str] = set()
    for text in channels:
        spec = parse_channel(text)
        if spec.role in given:
            raise LogError(f"--channel: {spec.role}= given twice")
        given.add(spec.role)
        old = specs.get(spec.role)
        if old is not None and old.name == spec.name:
            spec = replace(
                old, unit=spec.unit if spec.unit is not None else old.unit, source=spec.source
            )
        drop: tuple[str, ...] = ("duty", "battery") if spec.role == "voltage" else ()
        drop += ("voltage",) if spec.role in ("duty", "battery") else ()
        for role in drop:
            if role not in given:
                specs.pop(role, None)
        specs[spec.role] = spec
    if not specs:
        return None
    return ChannelMap(specs)
