"""Opening an MDF file with asammdf and taking out its channels and header entries.

The part of :mod:`throttlelab.logs.mdf4` that deals with asammdf and damaged files: a file
that is not MDF, truncated or damaged gives one :class:`Mdf4Error` naming it (asammdf
raises many kinds of exception, and its half-built objects print tracebacks from their
``__del__``; both are kept in here), and a record count the file cannot hold is refused
before asammdf loops over it. numpy; asammdf imported by :func:`import_asammdf`.
"""

from __future__ import annotations

import gc
import sys
import xml.etree.ElementTree as ET
from collections.abc import Collection, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..fileio import InputFileError, check_input_file

__all__ = [
    "Mdf4Error",
    "MdfChannels",
    "MdfExtraMissingError",
    "MdfGroups",
    "check_records",
    "import_asammdf",
    "opened_mdf",
    "read_channels",
    "read_groups",
]

_EXTRA = 'reading/writing MDF4 needs the mdf extra: pip install -e ".[mdf]"'
#: Most bytes of records one byte of file can hold (deflate expands at most about 1032:1).
_MAX_EXPANSION = 1100
#: Master channel sync types that are not time (MDF4: 2 angle, 3 distance, 4 index).
_NOT_TIME = {2: "angle", 3: "distance", 4: "index"}


class Mdf4Error(ValueError):
    """An MDF file is unreadable or invalid, or a log cannot be written; names file and field."""


class MdfExtraMissingError(Mdf4Error, ImportError):
    """asammdf (the ``mdf`` extra) is not installed."""


def import_asammdf(origin: str):
    """The asammdf module, or :class:`MdfExtraMissingError` (one line, naming ``origin``)."""
    try:
        import asammdf
    except ImportError:
        raise MdfExtraMissingError(f"{origin}: {_EXTRA}") from None
    return asammdf


@dataclass(frozen=True)
class MdfChannels:
    """What :func:`read_channels` took out of a file.

    Attributes
    ----------
    time_s : ndarray, shape (K,)
        The common master channel [s] (empty when no channel was read).
    channels : dict of str to (ndarray, str, str)
        Samples (float64, NaN where the file marks a sample invalid), unit and comment.
    available : list of str
        Names of every channel of the file but the masters (for messages).
    properties : dict of str to str
        The ``<e name="...">`` entries of the header comment's ``common_properties``.
    """

    time_s: np.ndarray
    channels: dict[str, tuple[np.ndarray, str, str]]
    available: list[str]
    properties: dict[str, str]


def read_channels(path: Path, names: Collection[str] | None) -> MdfChannels:
    """The numeric channels of ``path`` (only ``names``, if given) on their time base.

    Raises
    ------
    Mdf4Error
        The file is missing, not MDF, truncated or damaged, or its channels cannot be
        put on one time base (the message names the file and what is wrong).
    """
    origin = str(path)
    asammdf = import_asammdf(origin)
    mdf = _open(asammdf, path)
    try:
        return _collect(mdf, origin, names, path.stat().st_size)
    except Mdf4Error:
        raise
    except Exception as exc:  # noqa: BLE001 - asammdf raises many kinds on a damaged file
        raise Mdf4Error(f"{origin}: truncated or damaged MDF file ({_describe(exc)})") from None
    finally:
        mdf.close()


@dataclass(frozen=True)
class MdfGroups:
    """What :func:`read_groups` took out of a file: every channel group on its own time.

    Attributes
    ----------
    groups : list of (int, ndarray, dict of str to (ndarray, str, str))
        Each group read: its index, master time [s] and channels (values, unit, comment).
    available : list of (str, int)
        Every channel but the masters and its group.
    unusable : list of (str, int, str)
        Channels that are not numbers on a time base, with the reason.
    properties : dict of str to str
        The header comment's ``common_properties`` entries.
    """

    groups: list
    available: list
    unusable: list
    properties: dict[str, str]


def read_groups(path: Path, names: Collection[str] | None) -> MdfGroups:
    """Every channel group of ``path`` (only channels in ``names``, if given), each on its
    own master time; a name may be in several groups. Errors as :func:`read_channels`."""
    origin = str(path)
    mdf = _open(import_asammdf(origin), path)
    try:
        groups, available, unusable = _groups(mdf, origin, names, path.stat().st_size, unique=False)
        return MdfGroups(groups, available, unusable, _header_properties(mdf))
    except Mdf4Error:
        raise
    except Exception as exc:  # noqa: BLE001 - asammdf raises many kinds on a damaged file
        raise Mdf4Error(f"{origin}: truncated or damaged MDF file ({_describe(exc)})") from None
    finally:
        mdf.close()


@contextmanager
def opened_mdf(path: Path) -> Iterator:
    """``path`` opened as an ``asammdf.MDF`` (closed on leaving), for readers of other
    layouts than channels on a time base (CAN bus logging).

    Raises
    ------
    Mdf4Error
        The file is missing, not MDF, truncated or damaged, or asammdf is missing.
    """
    mdf = _open(import_asammdf(str(path)), path)
    try:
        yield mdf
    finally:
        mdf.close()


def check_records(group, gi: int, origin: str, size: int) -> None:
    """Refuse a record count of channel group ``gi`` that a file of ``size`` bytes cannot
    hold (asammdf would loop over it for minutes); Mdf4Error naming the file."""
    _check_cycles(group, gi, origin, size)


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300]


def _open(asammdf, path: Path):
    """The opened ``asammdf.MDF``, or an Mdf4Error saying why the file is not readable."""
    origin = str(path)
    try:
        check_input_file(path, what="MDF file")
        with open(path, "rb") as fh:
            head = fh.read(8)
    except InputFileError as exc:
        raise Mdf4Error(str(exc)) from None
    except OSError as exc:
        raise Mdf4Error(f"{origin}: cannot read MDF file ({exc.strerror})") from None
    if not (head.startswith(b"MDF") or head == b"UnFinMF "):
        start = f"it starts with {head!r}" if head else "it is empty"
        raise Mdf4Error(f"{origin}: not an MDF file ({start}; an MDF file starts with 'MDF')")
    failure = ""
    with _quiet_asammdf_del():
        before = _older_collections()
        try:
            return asammdf.MDF(path)
        except Exception as exc:  # noqa: BLE001 - asammdf raises many kinds on a damaged file
            failure = _describe(exc)
        # The half-built objects (in reference cycles) fail in __del__: collect them here.
        # They are young unless an older generation was collected meanwhile (a full
        # collection takes some 0.1 s with scipy loaded).
        gc.collect(2 if _older_collections() != before else 1)
    raise Mdf4Error(f"{origin}: truncated or damaged MDF file ({failure})")


def _older_collections() -> list[int]:
    return [g["collections"] for g in gc.get_stats()[1:]]


@contextmanager
def _quiet_asammdf_del() -> Iterator[None]:
    """Swallow the errors of asammdf's ``__del__`` of an object its constructor left half
    built (they would print a traceback to stderr); any other unraisable error passes."""
    previous = sys.unraisablehook

    def hook(unraisable) -> None:  # noqa: ANN001 - sys.UnraisableHookArgs
        if not str(getattr(unraisable.object, "__module__", "") or "").startswith("asammdf"):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def _collect(mdf, origin: str, names: Collection[str] | None, size: int) -> MdfChannels:
    groups, available, _unusable = _groups(mdf, origin, names, size, unique=True)
    t = groups[0][1] if groups else np.empty(0)
    for gi, other_t, other in groups[1:]:
        if not np.array_equal(other_t, t):
            g0, _, first = groups[0]
            raise Mdf4Error(
                f"{origin}: channels {', '.join(first)} (group {g0}, {t.size} samples) and "
                f"{', '.join(other)} (group {gi}, {other_t.size} samples) are on different "
                "time bases; resampling onto one is not done here (log them in one "
                "channel group, or read them separately with names=, or map them with "
                "--channel/--map, which resamples)"
            )
    merged = {n: v for _, _, found in groups for n, v in found.items()}
    return MdfChannels(t, merged, available, _header_properties(mdf))


def _groups(mdf, origin: str, names: Collection[str] | None, size: int, *, unique: bool):
    """The groups' ``(index, time, {name: (values, unit, comment)})``, every channel's
    ``(name, group)`` and the ``(name, group, reason)`` of those that are not channels.

    With ``unique``, a name in two groups, a non-numeric named channel and a group
    without a time master are errors; without, they are listed (the name qualified by
    its group, the others as unusable with the reason).
    """
    groups: list[tuple[int, np.ndarray, dict[str, tuple[np.ndarray, str, str]]]] = []
    where: dict[str, int] = {}
    available: list[tuple[str, int]] = []
    unusable: list[tuple[str, int, str]] = []
    for gi, group in enumerate(mdf.groups):
        master = mdf.masters_db.get(gi)
        found: dict[str, tuple[np.ndarray, str, str]] = {}
        for ci, ch in enumerate(group.channels):
            if ci == master or not ch.name:
                continue
            available.append((ch.name, gi))
            if names is not None and ch.name not in names:
                continue
            if not found:
                _check_cycles(group, gi, origin, size)
            sig = mdf.get(ch.name, gi, ci, ignore_invalidation_bits=True)
            samples = np.asarray(sig.samples)
            if samples.ndim != 1 or samples.dtype.kind not in "biuf":
                what = f"holds {samples.dtype} values of shape {samples.shape[1:]}"
                if not unique:
                    unusable.append((ch.name, gi, f"{what}, numbers expected"))
                    continue
                if names is None:
                    continue
                raise Mdf4Error(f"{origin}: channel {ch.name!r} {what}, numbers expected")
            if ch.name in where and unique:
                raise Mdf4Error(
                    f"{origin}: channel {ch.name!r} appears in channel groups "
                    f"{where[ch.name]} and {gi}; the name must be unique"
                )
            where[ch.name] = gi
            values = samples.astype(np.float64)
            if sig.invalidation_bits is not None:
                values[np.asarray(sig.invalidation_bits, dtype=bool)] = np.nan
            found[ch.name] = (values, str(sig.unit or ""), str(sig.comment or ""))
        if found:
            try:
                t = _master_time(mdf, gi, master, origin, found)
            except Mdf4Error as exc:
                if unique:
                    raise
                unusable += [(n, gi, str(exc).partition(": ")[2]) for n in found]
                continue
            short = next((n for n, v in found.items() if v[0].size != t.size), None)
            if short is not None:
                n = found[short][0].size
                raise Mdf4Error(
                    f"{origin}: channel {short!r} has {n} samples, its time "
                    f"channel {t.size} (a damaged file?)"
                )
            groups.append((gi, t, found))
    names_only = [n for n, _ in available] if unique else available
    return groups, names_only, unusable


def _check_cycles(group, gi: int, origin: str, size: int) -> None:
    """Refuse a record count the file cannot hold (asammdf would loop over it for minutes)."""
    cg = group.channel_group
    cycles = int(getattr(cg, "cycles_nr", 0))
    record = int(getattr(cg, "samples_byte_nr", 0)) + int(getattr(cg, "invalidation_bytes_nr", 0))
    if cycles * max(record, 1) > _MAX_EXPANSION * size:
        raise Mdf4Error(
            f"{origin}: channel group {gi} claims {cycles} records of {record} "
            f"bytes, more than a file of {size} bytes can hold (a damaged "
            "file?)"
        )


def _master_time(mdf, gi: int, master: int | None, origin: str, found: Mapping) -> np.ndarray:
    """The time [s] of channel group ``gi``, or an Mdf4Error if it has none in seconds."""
    if master is None:
        raise Mdf4Error(
            f"{origin}: channel group {gi} ({', '.join(found)}) has no master (time) channel"
        )
    ch = mdf.groups[gi].channels[master]
    kind = _NOT_TIME.get(getattr(ch, "sync_type", 1))
    unit = str(getattr(ch, "unit", "") or "").strip()
    if kind or unit not in ("", "s"):
        what = f"is {kind}, not time" if kind else f"is in {unit!r}, expected 's'"
        raise Mdf4Error(f"{origin}: master channel {ch.name!r} of group {gi} {what}")
    return np.asarray(mdf.get_master(gi), dtype=np.float64)


def _header_properties(mdf) -> dict[str, str]:
    """The ``<e name="...">`` entries of the header's ``common_properties`` (first wins)."""
    try:
        root = ET.fromstring(mdf.header.comment)
    except (ET.ParseError, TypeError, ValueError, AttributeError):
        return {}  # a plain-text comment (or none): no entries
    props = root.find("common_properties")
    out: dict[str, str] = {}
    for e in props.iter("e") if props is not None else ():
        name = e.get("name")
        if name and name not in out:
            out[name] = e.text or ""
    return out
