"""MDF4 files of any tool (INCA, CANape, a Vector logger, the rig) as a raw log.

Every channel group is read on its own master time, every numeric channel with the unit
and comment the file gives; a name in two groups is kept twice, its group index telling
them apart (``NAME@GROUP``); text, array and structure channels and groups whose master
is not time are listed as unusable with the reason. With a DBC (``--dbc``) the file is
read as CAN bus logging instead (:mod:`.mdf_bus`). The rig's header entries become the
metadata and its completeness flag is kept. asammdf (the ``mdf`` extra) through
:mod:`._mdf_file`, which turns a truncated or damaged file into one error naming it.
"""

from __future__ import annotations

from pathlib import Path

from ._mdf_file import Mdf4Error, read_groups
from .base import Channel, LogError, RawLog, ReadOptions, Unusable
from .mdf4 import COMPLETE_KEY, REASON_KEY

__all__ = ["read_mdf_log"]


def read_mdf_log(path: Path, options: ReadOptions) -> RawLog:
    """Read an MDF file (4 or 3) as a :class:`~.base.RawLog` (a :class:`~.base.LogReader`).

    Raises
    ------
    LogError
        The file is missing, not MDF, truncated or damaged, or asammdf is missing; a
        time name is given (MDF channels carry their master time). With a DBC the
        file's CAN bus logging is decoded (:mod:`.mdf_bus`) and its errors are those.
    """
    origin = str(path)
    if options.time is not None:
        raise LogError(
            f"{origin}: time=: an MDF channel has its group's master time; "
            "time= names the time vector of a MATLAB or CSV file"
        )
    if options.dbc is not None:
        from .mdf_bus import read_mdf_bus_log

        return read_mdf_bus_log(path, options)
    try:
        got = read_groups(path, options.names)
    except Mdf4Error as exc:
        raise LogError(str(exc)) from None
    meta = dict(got.properties)
    flag = meta.pop(COMPLETE_KEY, "true").strip().lower()
    reason = meta.pop(REASON_KEY, "")
    channels = [
        Channel(name=name, values=values, time_s=t, unit=unit, group=str(gi), comment=comment)
        for gi, t, found in got.groups
        for name, (values, unit, comment) in found.items()
    ]
    return RawLog(
        path=origin,
        kind="MDF4",
        channels=tuple(channels),
        meta=meta,
        complete=flag != "false",
        reason=reason if flag == "false" else "",
        unusable=tuple(Unusable(n, str(g), why) for n, g, why in got.unusable),
        available=tuple((n, str(g)) for n, g in got.available),
    )
