"""CAN bus logging inside MDF4 (Vector loggers, CANape, python-can) decoded with a DBC.

An MDF4 bus log (ASAM MDF 4.1 bus logging) holds the frames, not the signals: channel
groups flagged as bus events with a CAN source, whose structure channel
``CAN_DataFrame`` has the members ``ID``, ``IDE``, ``DLC``, ``DataLength`` and
``DataBytes`` (error and remote frames in groups of their own, ``CAN_ErrorFrame`` and
``CAN_RemoteFrame``). The frames of every data-frame group are read with asammdf, merged
in the order of time and decoded exactly as an ASC or BLF trace is
(:func:`.can_trace.decode_frames`): each signal of each message of the DBC a channel with
the DBC's unit, on the times of its frames from the log's first frame, its group the
message's name. Times are the groups' master channels (seconds from the header's start),
so nothing of their resolution is lost to an absolute epoch. asammdf (the ``mdf`` extra),
cantools (the ``rig`` extra).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from ._mdf_file import Mdf4Error, check_records, opened_mdf
from .base import LogError, RawLog, ReadOptions
from .can_trace import decode_frames, load_dbc

__all__ = ["KIND", "read_mdf_bus_log"]

#: The format's name in messages and listings.
KIND = "MDF4 bus logging"
#: MDF4 channel group flag: the group holds bus events (ASAM MDF 4.1, cg_flags bit 1).
_BUS_EVENT = 0x02
#: Source type bus and bus type CAN (ASAM MDF 4.1, SI block).
_SOURCE_BUS, _BUS_CAN = 2, 2
#: An extended identifier may be flagged in bit 31 of the ID where no IDE member is stored.
_EXT_FLAG, _ID_MASK = 0x8000_0000, 0x1FFF_FFFF
#: CAN FD data lengths of DLC 9 .. 15.
_FD_LENGTHS = {9: 12, 10: 16, 11: 20, 12: 24, 13: 32, 14: 48, 15: 64}


def _is_can_bus(group) -> bool:
    cg = group.channel_group
    source = getattr(cg, "acq_source", None)
    if not int(getattr(cg, "flags", 0)) & _BUS_EVENT:
        return False
    if source is None:  # some writers omit the source: the names tell
        return True
    return bool(int(source.source_type) & _SOURCE_BUS) and int(source.bus_type) == _BUS_CAN


def _member(samples: np.ndarray, kind: str, name: str) -> np.ndarray | None:
    field = f"{kind}.{name}"
    names = samples.dtype.names or ()
    return samples[field] if field in names else None


def _payloads(samples: np.ndarray, kind: str, n: int) -> list[bytes]:
    """The data bytes of every frame, cut to its data length (DataLength, else DLC)."""
    data = _member(samples, kind, "DataBytes")
    if data is None:
        return [b""] * n
    length: np.ndarray | list[int] | None = _member(samples, kind, "DataLength")
    if length is None:
        dlc = _member(samples, kind, "DLC")
        length = None if dlc is None else [_FD_LENGTHS.get(int(d), int(d)) for d in dlc]
    out = []
    for i in range(n):
        row = data[i]
        raw = (
            bytes(row)
            if isinstance(row, bytes | bytearray)
            else np.asarray(row).astype(np.uint8).tobytes()
        )
        out.append(raw if length is None else raw[: int(length[i])])
    return out


def _group_frames(mdf, gi: int, kind: str, origin: str) -> list[tuple[float, int, bool, bytes]]:
    sig = mdf.get(kind, gi, raw=False, ignore_invalidation_bits=True)
    samples = np.asarray(sig.samples)
    t = np.asarray(sig.timestamps, dtype=np.float64)
    if samples.dtype.names is None or t.size != samples.size:
        raise Mdf4Error(
            f"{origin}: channel group {gi}: {kind} is not a structure of "
            f"{t.size} frames (a damaged file?)"
        )
    ids = _member(samples, kind, "ID")
    if ids is None:
        raise Mdf4Error(f"{origin}: channel group {gi}: {kind} has no member ID")
    ids = np.asarray(ids, dtype=np.uint64)
    ide = _member(samples, kind, "IDE")
    ext = (ids & _EXT_FLAG) != 0 if ide is None else np.asarray(ide) != 0
    payload = _payloads(samples, kind, t.size)
    return [(float(t[i]), int(ids[i]) & _ID_MASK, bool(ext[i]), payload[i]) for i in range(t.size)]


def _read_frames(path: Path) -> tuple[list, Counter, float | None, list[str]]:
    """Every data frame ``(time, id, extended, data)`` in the order of time, the counts of
    error and remote frames, the header's start [s since the epoch] and the file's
    channel names (for the message when it holds no bus logging)."""
    origin, size = str(path), path.stat().st_size
    frames: list = []
    skipped: Counter = Counter()
    names: list[str] = []
    with opened_mdf(path) as mdf:
        try:
            for gi, group in enumerate(mdf.groups):
                members = {ch.name for ch in group.channels}
                names += [n for n in members if n and "." not in n and n != "time"]
                if not _is_can_bus(group):
                    continue
                count = int(getattr(group.channel_group, "cycles_nr", 0))
                if "CAN_DataFrame" in members:
                    if count:
                        check_records(group, gi, origin, size)
                        frames += _group_frames(mdf, gi, "CAN_DataFrame", origin)
                    names.append("CAN_DataFrame")
                elif "CAN_ErrorFrame" in members:
                    skipped["error_frames"] += count
                elif "CAN_RemoteFrame" in members:
                    skipped["remote_frames"] += count
            try:
                start = float(mdf.header.start_time.timestamp())
            except (AttributeError, OverflowError, OSError, ValueError):
                start = None
        except Mdf4Error:
            raise
        except Exception as exc:  # noqa: BLE001 - asammdf raises many kinds on a damaged file
            text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300]
            raise Mdf4Error(f"{origin}: truncated or damaged MDF file ({text})") from None
    frames.sort(key=lambda f: f[0])  # stable: the groups' own order among equal times
    return frames, skipped, start, list(dict.fromkeys(names))


def read_mdf_bus_log(path: Path, options: ReadOptions) -> RawLog:
    """Read the CAN bus logging of an MDF4 file, decoded with ``options.dbc`` (a LogReader).

    Raises
    ------
    LogError
        The DBC or the file unreadable (missing, not MDF, truncated or damaged), the file
        holds no CAN bus logging (no ``CAN_DataFrame`` channel group; the message lists
        its channels), or no frame of the DBC's messages (the message lists the
        identifiers seen and the DBC's).
    """
    origin = str(path)
    if options.dbc is None:
        raise LogError(f"{origin}: CAN bus logging is decoded with a DBC: give --dbc FILE")
    db = load_dbc(options.dbc, origin)
    try:
        frames, skipped, start, names = _read_frames(path)
    except Mdf4Error as exc:
        raise LogError(str(exc)) from None
    if "CAN_DataFrame" not in names:
        listed = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "") or "none"
        raise LogError(
            f"{origin}: --dbc: no CAN bus logging in this MDF file (no "
            f"CAN_DataFrame channel group; its channels: {listed}); without "
            "--dbc its channels are read as they are"
        )
    first = None if start is None or not frames else start + frames[0][0]
    return decode_frames(origin, KIND, frames, skipped, db, options, start_time=first)
