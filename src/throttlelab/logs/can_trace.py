"""CAN traces (Vector ASC and BLF) decoded with a DBC as a raw log.

The frames are read with python-can's readers (:class:`can.ASCReader`,
:class:`can.BLFReader`) and decoded with cantools (physical values: raw x factor +
offset; value tables not applied). Each signal of each message of the DBC seen in the
trace is a channel: its unit from the DBC, its time base the times of the frames that
carried it (a multiplexed signal only those of its multiplexer value), its group the
message's name. Times are from the first frame of the trace (the trace's absolute start
goes into the metadata as ``start_time``). Error, remote and undecodable frames (a wrong
length) are counted in the metadata, never decoded. :func:`decode_frames` is the decoding
alone, shared with CAN bus logging in MDF4 (:mod:`.mdf_bus`). python-can and cantools
(the ``rig`` extra).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from .base import Channel, LogError, RawLog, ReadOptions

__all__ = ["decode_frames", "load_dbc", "read_can_trace"]

#: Size [bytes] of a BLF file's header (python-can's and Vector's).
_BLF_HEADER = 144
_EXTRA = 'CAN traces need python-can and cantools (the rig extra): pip install -e ".[rig]"'


def _libraries(origin: str):
    try:
        import can
        import cantools
    except ImportError:
        raise LogError(f"{origin}: {_EXTRA}") from None
    return can, cantools


def _database(dbc: Path, cantools):
    from ..fileio import InputFileError, check_input_file

    try:
        check_input_file(dbc, what="DBC file")
        return cantools.database.load_file(str(dbc), database_format="dbc", strict=False)
    except InputFileError as exc:
        raise LogError(f"--dbc: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - cantools raises many kinds on a bad DBC
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:200]
        raise LogError(f"{dbc}: not a readable DBC file ({text})") from None


def _frames(path: Path, can):
    """``(time, id, extended, data)`` of every data frame, counts of the others and why
    the trace was cut short ("" when its logger closed it)."""
    reader_cls = can.BLFReader if path.suffix.lower() == ".blf" else can.ASCReader
    frames: list[tuple[float, int, bool, bytes]] = []
    skipped: Counter[str] = Counter()
    try:
        reader = reader_cls(str(path))
        try:
            for msg in reader:
                if msg.is_error_frame:
                    skipped["error_frames"] += 1
                elif msg.is_remote_frame:
                    skipped["remote_frames"] += 1
                else:
                    frames.append(
                        (msg.timestamp, msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
                    )
            cut_short = _cut_short(path, reader)
        finally:
            reader.stop()
    except Exception as exc:  # noqa: BLE001 - the readers raise many kinds on bad files
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:200]
        raise LogError(
            f"{path}: truncated or damaged {path.suffix[1:].upper()} trace ({text})"
        ) from None
    return frames, skipped, cut_short


def read_can_trace(path: Path, options: ReadOptions) -> RawLog:
    """Read an ASC or BLF trace, decoded with ``options.dbc`` (a LogReader).

    Raises
    ------
    LogError
        No DBC given, the DBC or the trace unreadable, or no frame of the DBC's messages
        in the trace (the message lists the identifiers seen and the DBC's).
    """
    origin = str(path)
    if options.dbc is None:
        raise LogError(
            f"{origin}: a CAN trace is decoded with a DBC: give --dbc FILE (the "
            "rig's: src/throttlelab/rig/throttlelab_valve.dbc)"
        )
    if options.time is not None:
        raise LogError(
            f"{origin}: time=: a CAN signal's time is its frames'; time= names "
            "the time vector of a MATLAB or CSV file"
        )
    can, _ = _libraries(origin)
    db = load_dbc(options.dbc, origin)
    frames, skipped, cut_short = _frames(path, can)
    return decode_frames(
        origin, path.suffix[1:].upper(), frames, skipped, db, options, cut_short=cut_short
    )


def load_dbc(dbc: Path, origin: str):
    """The cantools database of ``dbc`` (for the log ``origin``), or a LogError naming it."""
    _, cantools = _libraries(origin)
    return _database(dbc, cantools)


def decode_frames(
    origin: str,
    kind: str,
    frames: list,
    skipped: Counter,
    db,
    options: ReadOptions,
    *,
    start_time: float | None = None,
    cut_short: str = "",
) -> RawLog:
    """The raw log of CAN data frames decoded with a cantools database.

    Parameters
    ----------
    origin : str
        The file (in messages).
    kind : str
        The format's name ("ASC", "BLF", "MDF4 bus logging").
    frames : list of (float, int, bool, bytes)
        Time [s], identifier, extended identifier and payload of every data frame, in
        the order of time.
    skipped : Counter
        Counts of frames not decoded so far (error, remote frames); added to here.
    db : cantools.database.Database
        The DBC.
    options : ReadOptions
        ``dbc`` (named in messages and metadata) and ``names`` (the signals to keep).
    start_time : float, optional, keyword-only
        The trace's absolute start [s] for the metadata (default: the first frame's time).
    cut_short : str, optional, keyword-only
        Why the trace ended before its logger closed it: the log is marked incomplete
        with this reason ("": complete).

    Raises
    ------
    LogError
        No frame of a message of the DBC (the message lists the identifiers seen and
        the DBC's).
    """
    by_id = {(m.frame_id, bool(m.is_extended_frame)): m for m in db.messages}
    start = frames[0][0] if frames else 0.0
    samples: dict[tuple[str, str], tuple[list[float], list[float]]] = {}
    seen: Counter = Counter()
    for stamp, fid, ext, data in frames:
        msg = by_id.get((fid, ext))
        if msg is None:
            seen[(fid, ext)] += 1
            continue
        try:
            decoded = msg.decode(data, decode_choices=False, scaling=True)
        except Exception:  # noqa: BLE001 - a frame of a wrong length or layout
            skipped[f"undecodable_{msg.name}"] += 1
            continue
        for sig, value in decoded.items():
            if options.names is not None and sig not in options.names:
                continue
            ts, vs = samples.setdefault((msg.name, sig), ([], []))
            ts.append(stamp - start)
            vs.append(float(value))
    present = {by_id[k].name for k in {(f[1], f[2]) for f in frames} if k in by_id}
    if not present:
        ids = ", ".join(_id_text(i, e) for i, e in sorted(seen)[:8]) or "none"
        own = ", ".join(_id_text(m.frame_id, bool(m.is_extended_frame)) for m in db.messages[:8])
        raise LogError(
            f"{origin}: no frame of a message of {options.dbc} ({len(frames)} "
            f"frames, identifiers {ids}; the DBC has {own}"
            f"{_kind_hint(seen, by_id)}){'; ' + cut_short if cut_short else ''}"
        )
    units = {
        (m.name, s.name): (s.unit or "", s.comment or "") for m in db.messages for s in m.signals
    }
    channels = [
        Channel(
            name=sig,
            values=np.asarray(vs),
            time_s=np.asarray(ts),
            group=name,
            unit=units[(name, sig)][0],
            comment=units[(name, sig)][1],
        )
        for (name, sig), (ts, vs) in samples.items()
    ]
    available = tuple((s.name, m.name) for m in db.messages if m.name in present for s in m.signals)
    first = start if start_time is None else start_time
    meta = {"start_time": repr(first), "dbc": str(options.dbc), "frames": str(len(frames))}
    meta.update({k: str(v) for k, v in skipped.items()})
    if seen:
        meta["other_frames"] = str(sum(seen.values()))
    return RawLog(
        path=origin,
        kind=kind,
        channels=tuple(channels),
        meta=meta,
        available=available,
        complete=not cut_short,
        reason=cut_short,
    )


def _id_text(fid: int, extended: bool) -> str:
    return f"0x{fid:X}" + (" (extended)" if extended else "")


def _kind_hint(seen: Counter, by_id: dict) -> str:
    """Where the trace's identifier is a DBC message's but of the other frame format."""
    for fid, ext in sorted(seen):
        other = by_id.get((fid, not ext))
        if other is not None:
            mine, theirs = ("extended", "standard") if ext else ("standard", "extended")
            return (
                f"; 0x{fid:X} is sent with {mine} identifiers, the DBC's {other.name} "
                f"has a {theirs} one"
            )
    return ""


def _cut_short(path: Path, reader) -> str:
    """Why a trace ended before its logger closed it ("" when it did not).

    A BLF file's header gives the file's size, written when its logger closes it: a file
    shorter than that was cut, one whose header holds only the header's own size was
    never closed. An ASC trace's logger ends it with ``End TriggerBlock``.
    """
    size = path.stat().st_size
    if path.suffix.lower() == ".blf":
        stated = int(getattr(reader, "file_size", 0) or 0)
        if stated > size:
            return f"cut short: its header gives {stated} bytes, the file has {size}"
        if 0 < stated < size and stated <= _BLF_HEADER:
            return "not closed by its logger (the header gives no file size)"
        return ""
    with open(path, "rb") as fh:
        fh.seek(max(0, size - 256))
        tail = fh.read().rstrip().splitlines()
    if not tail or not tail[-1].strip().lower().startswith(b"end triggerblock"):
        return "cut short: no 'End TriggerBlock' line at its end"
    return ""
