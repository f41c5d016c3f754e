"""MDF4 logs: channels on one time base with units and comments, metadata in the header.

A log written by :func:`write_mdf4` holds one channel group: the master channel ``time``
[s] and one channel per logged quantity with its unit and comment. The file's header
comment (an XML ``HDcomment``) holds the metadata as ``<common_properties>`` entries
``<e name="key">value</e>``, with two more saying whether the experiment ran to its end:
``throttlelab_complete`` (``true``/``false``) and ``throttlelab_incomplete_reason``.
asammdf builds a file in memory and writes it at once; :func:`write_mdf4` writes it to a
temporary name in the target's folder (``.NAME.XXXXXXXX.part``) and renames it into place,
so a failure never leaves a partial file, and an existing file is replaced only by a
whole one.

:func:`read_mdf4` reads such a log and the MDF files of other tools (whatever asammdf
opens: MDF 4 and 3): the numeric channels of every channel group, which must share one
time base (resampling is not done here). A file without the completeness entry counts as
complete. :func:`measurement_columns` maps a log onto the columns of a measurement file
(:mod:`throttlelab.identify.measurements`) and checks the units.

numpy, and asammdf (the ``mdf`` extra) imported only when a file is read or written;
the dealings with asammdf and damaged files are in :mod:`._mdf_file`.
"""

from __future__ import annotations

import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fileio import replace_atomic
from ._mdf_file import Mdf4Error, MdfExtraMissingError, import_asammdf, read_channels

__all__ = [
    "COMPLETE_KEY",
    "MDF4_SUFFIXES",
    "MEASUREMENT_CHANNELS",
    "REASON_KEY",
    "Mdf4Error",
    "Mdf4Log",
    "MdfExtraMissingError",
    "measurement_columns",
    "read_mdf4",
    "write_mdf4",
]

#: File names read and written as MDF.
MDF4_SUFFIXES = (".mf4", ".mdf")
#: Header entries of the completeness of a log.
COMPLETE_KEY = "throttlelab_complete"
REASON_KEY = "throttlelab_incomplete_reason"
#: Name of the master (time) channel written.
MASTER_NAME = "time"
#: Channels of a measurement: name -> (unit, required).
MEASUREMENT_CHANNELS: dict[str, tuple[str, bool]] = {
    "angle_rad": ("rad", True),
    "voltage_V": ("V", True),
    "current_A": ("A", False),
}
#: Characters XML 1.0 cannot hold (asammdf would fail on them in the header comment).
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _frozen(a: object) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Mdf4Log:
    """The channels of an MDF file on their common time base, and its metadata.

    Attributes
    ----------
    time_s : ndarray, shape (K,)
        The master channel [s].
    channels : dict of str to ndarray, shape (K,)
        The numeric channels by name, as float64 (integers converted; a sample the file
        marks invalid is NaN).
    units : dict of str to str
        Unit of each channel ("" where the file gives none).
    meta : dict of str to str
        The header's ``common_properties`` entries, without the two completeness entries.
    complete : bool
        Whether the experiment ran to its end (``True`` when the file does not say).
    reason : str
        Why it did not ("" when complete).
    comments : dict of str to str
        Comment of each channel ("" where the file gives none).
    """

    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    units: dict[str, str]
    meta: dict[str, str] = field(default_factory=dict)
    complete: bool = True
    reason: str = ""
    comments: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _frozen(self.time_s)
        if t.ndim != 1:
            raise Mdf4Error(f"time_s: expected one dimension, got shape {t.shape}")
        channels = {str(k): _frozen(v) for k, v in self.channels.items()}
        for name, a in channels.items():
            if a.shape != t.shape:
                raise Mdf4Error(f"channels[{name!r}]: {a.size} samples, time_s has {t.size}")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "channels", channels)
        for attr in ("units", "meta", "comments"):
            object.__setattr__(self, attr, {str(k): str(v) for k, v in getattr(self, attr).items()})


# --------------------------------------------------------------------------- writing
def write_mdf4(
    path: str | Path,
    *,
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray],
    units: Mapping[str, str],
    comments: Mapping[str, str] | None = None,
    meta: Mapping[str, str] | None = None,
    complete: bool = True,
    reason: str = "",
) -> Path:
    """Write channels on one time base as an MDF 4.10 file (atomically); returns the path.

    Parameters
    ----------
    path : str or Path
        The file (``.mf4``); its folder is created if missing.
    time_s : array_like, shape (K,), keyword-only
        Sample instants [s], finite and strictly increasing (K may be 0).
    channels : mapping of str to array_like, shape (K,), keyword-only
        At least one channel; numbers (NaN allowed: a sample not measured); integers are
        stored as integers, the rest as float64. ``time`` is the master's name.
    units : mapping of str to str, keyword-only
        The unit of every channel ("" for none), and of no other.
    comments : mapping of str to str, optional, keyword-only
        Comments of some channels.
    meta : mapping of str to str, optional, keyword-only
        Header entries (what produced the log); values are stored as text. Whitespace
        around a line break in a value is not kept (asammdf indents the XML), characters
        XML cannot hold become U+FFFD.
    complete : bool, keyword-only
        Whether the experiment ran to its end.
    reason : str, keyword-only
        Why it did not (only with ``complete=False``).

    Raises
    ------
    Mdf4Error
        An argument is invalid (the message names it and the file) or asammdf is missing.
    OSError
        The file system refused the write; no file is left at ``path`` (an existing one
        is unchanged) and no temporary file remains.
    """
    path = Path(path)
    t, cols = _checked_channels(path, time_s, channels, units, comments)
    header = _header_xml(path, meta or {}, complete, reason)
    asammdf = import_asammdf(str(path))
    comments = comments or {}
    mdf = asammdf.MDF(version="4.10")
    try:
        mdf.append(
            [
                asammdf.Signal(a, t, name=n, unit=units[n], comment=comments.get(n, ""))
                for n, a in cols.items()
            ],
            comment="throttlelab log",
        )
        mdf.header.comment = header
        path.parent.mkdir(parents=True, exist_ok=True)

        def save(tmp: Path) -> None:
            with open(tmp, "r+b") as fh:  # a file object: asammdf writes under no other name
                mdf.save(fh)
                fh.flush()
                os.fsync(fh.fileno())

        replace_atomic(path, save, suffix=".part")
    finally:
        mdf.close()
    return path


def _checked_channels(
    path: Path,
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray],
    units: Mapping[str, str],
    comments: Mapping[str, str] | None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The time and channel arrays to write, or an Mdf4Error naming the bad argument."""
    try:
        t = np.asarray(time_s, dtype=np.float64)
    except (TypeError, ValueError):
        raise Mdf4Error(f"{path}: time_s: not an array of numbers") from None
    if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise Mdf4Error(
            f"{path}: time_s: must be one-dimensional, finite and strictly increasing [s]"
        )
    if not channels:
        raise Mdf4Error(f"{path}: channels: at least one channel is needed")
    cols: dict[str, np.ndarray] = {}
    for name, values in channels.items():
        if not isinstance(name, str) or not name.strip() or name == MASTER_NAME:
            raise Mdf4Error(
                f"{path}: channels: invalid name {name!r} (non-empty text, not "
                f"{MASTER_NAME!r}, the master channel)"
            )
        a = np.asarray(values)
        if a.dtype.kind == "b":
            a = a.astype(np.uint8)
        elif a.dtype.kind not in "iu":
            try:
                a = a.astype(np.float64)
            except (TypeError, ValueError):
                raise Mdf4Error(f"{path}: channels[{name!r}]: not numbers") from None
        if a.shape != t.shape:
            raise Mdf4Error(f"{path}: channels[{name!r}]: shape {a.shape}, time_s has {t.shape}")
        cols[name] = a
    for what, mapping in (("units", units), ("comments", comments or {})):
        extra = sorted(set(mapping) - set(cols), key=str)
        if extra:
            raise Mdf4Error(f"{path}: {what}[{extra[0]!r}]: no such channel")
        bad = next((k for k, v in mapping.items() if not isinstance(v, str)), None)
        if bad is not None:
            raise Mdf4Error(f"{path}: {what}[{bad!r}]: expected text, got {mapping[bad]!r}")
    missing = [n for n in cols if n not in units]
    if missing:
        raise Mdf4Error(f'{path}: units: no unit for channel {missing[0]!r} ("" for none)')
    return t, cols


def _header_xml(path: Path, meta: Mapping[str, str], complete: bool, reason: str) -> str:
    """The ``HDcomment`` XML of a log's metadata and completeness."""
    if not isinstance(complete, bool):
        raise Mdf4Error(f"{path}: complete: expected True or False, got {complete!r}")
    if complete and reason:
        raise Mdf4Error(f"{path}: reason: a complete log has no reason to be incomplete")
    for key in meta:
        if not isinstance(key, str) or not key.strip():
            raise Mdf4Error(f"{path}: meta: invalid key {key!r} (non-empty text expected)")
        if key in (COMPLETE_KEY, REASON_KEY):
            raise Mdf4Error(f"{path}: meta[{key!r}]: reserved, set by complete= and reason=")
    entries = {**meta, COMPLETE_KEY: "true" if complete else "false", REASON_KEY: reason}
    root = ET.Element("HDcomment")
    ET.SubElement(root, "TX").text = "throttlelab log"
    props = ET.SubElement(root, "common_properties")
    for key, value in entries.items():
        ET.SubElement(props, "e", name=_xml_text(key)).text = _xml_text(str(value))
    return ET.tostring(root, encoding="unicode")


def _xml_text(text: str) -> str:
    return _NOT_XML.sub("\ufffd", text)


# --------------------------------------------------------------------------- reading
def read_mdf4(path: str | Path, *, names: Collection[str] | None = None) -> Mdf4Log:
    """Read the channels of an MDF file (4 or 3, from any tool) and its metadata.

    Parameters
    ----------
    path : str or Path
        The file.
    names : collection of str, optional, keyword-only
        Read only these channels (those the file has); the other channel groups are not
        read, and need not share the time base. Default: every numeric channel (arrays,
        structures and text are left out).

    Returns
    -------
    Mdf4Log

    Raises
    ------
    Mdf4Error
        The file is missing, not MDF, truncated or damaged; its channels are on different
        time bases (the message names them), a name appears in two groups, a master
        channel is not time [s], a named channel does not hold numbers; or asammdf is
        missing (:class:`MdfExtraMissingError`, also an ImportError).
    """
    return _read(Path(path), names)[0]


def _read(path: Path, names: Collection[str] | None) -> tuple[Mdf4Log, list[str]]:
    """The log and the names of all the file's channels (for messages)."""
    got = read_channels(path, names)
    meta = dict(got.properties)
    flag = meta.pop(COMPLETE_KEY, "true").strip().lower()
    reason = meta.pop(REASON_KEY, "")
    if flag not in ("true", "false"):
        raise Mdf4Error(f"{path}: header entry {COMPLETE_KEY} = {flag!r}, expected true or false")
    log = Mdf4Log(
        time_s=got.time_s,
        channels={n: v[0] for n, v in got.channels.items()},
        units={n: v[1] for n, v in got.channels.items()},
        meta=meta,
        complete=flag == "true",
        reason=reason if flag == "false" else "",
        comments={n: v[2] for n, v in got.channels.items()},
    )
    return log, got.available


# --------------------------------------------------------------------------- measurements
def measurement_columns(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The columns and metadata of a measurement held in an MDF log.

    Reads the channels of :data:`MEASUREMENT_CHANNELS` (``angle_rad`` [rad],
    ``voltage_V`` [V], optionally ``current_A`` [A]; the others are not read) and the
    master as ``time_s``. A unit given and not the expected one is an error, a unit left
    empty is taken as expected. An incomplete log is returned with a warning naming the
    file and the reason. The values are not checked here (the measurement loader does).

    Returns
    -------
    (dict of str to ndarray, dict of str to str)
        ``time_s``, ``voltage_V``, ``angle_rad`` and ``current_A`` when present; the meta.

    Raises
    ------
    Mdf4Error
        As :func:`read_mdf4`; a required channel is missing or a unit is wrong (the
        message names the file, the channel and the unit expected).
    """
    path = Path(path)
    log, available = _read(path, MEASUREMENT_CHANNELS)
    data = {"time_s": log.time_s}
    for name, (unit, required) in MEASUREMENT_CHANNELS.items():
        if name not in log.channels:
            if required:
                listed = ", ".join(available[:20]) + (", ..." if len(available) > 20 else "")
                raise Mdf4Error(
                    f"{path}: missing channel {name!r} [{unit}] (the file has "
                    f"{listed or 'no channels'}; a measurement needs angle_rad [rad], "
                    "voltage_V [V] and optionally current_A [A])"
                )
            continue
        got = log.units.get(name, "").strip()
        if got and got != unit:
            raise Mdf4Error(f"{path}: channel {name!r} is in {got!r}, expected {unit!r}")
        data[name] = log.channels[name]
    if not log.complete:
        warnings.warn(
            f"{path}: incomplete log ({log.reason or 'no reason given'}); its samples up "
            "to where it stopped are used",
            UserWarning,
            stacklevel=4,  # the caller of load_measurement
        )
    return data, log.meta
