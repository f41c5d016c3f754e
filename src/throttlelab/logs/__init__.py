"""Log files of experiments: the rig's MDF4 logs, and field logs of any tool.

The rig writes and reads MDF4 (ASAM MDF 4.1) with :mod:`.mdf4`. Field logs (MDF4 of
INCA, CANape or a Vector logger, MATLAB ``.mat`` of Simulink or dSPACE ControlDesk, CAN
traces ``.asc``/``.blf`` and MDF4 CAN bus logging with a DBC, CSV and Parquet tables) are
read by one reader per format behind one protocol (:mod:`.base`: a :class:`RawLog` of
channels, each with its unit and its own time base; :mod:`.read` picks the reader by
suffix: :mod:`.mdf_log`, :mod:`.mat`, :mod:`.can_trace`, :mod:`.table`; :mod:`.mdf_log`
hands an MDF4 with a DBC to :mod:`.mdf_bus`), mapped onto a measurement by a channel map
(:mod:`.channels`, :mod:`.units`, :mod:`.mapping`; slower channels resampled onto the
fastest one's grid, split at gaps by :mod:`.resample`) and checked (:mod:`.checks`).
Every format's library is imported only when a file of it is read.
"""

from __future__ import annotations

from .base import Channel, LogError, LogReader, RawLog, ReadOptions
from .channels import ChannelMap, ChannelSpec, channel_map
from .mapping import MappedLog, map_log, read_mapped
from .mdf4 import MDF4_SUFFIXES, Mdf4Error, Mdf4Log, read_mdf4, write_mdf4
from .read import LOG_SUFFIXES, read_log

__all__ = [
    "LOG_SUFFIXES",
    "MDF4_SUFFIXES",
    "Channel",
    "ChannelMap",
    "ChannelSpec",
    "LogError",
    "LogReader",
    "MappedLog",
    "Mdf4Error",
    "Mdf4Log",
    "RawLog",
    "ReadOptions",
    "channel_map",
    "map_log",
    "read_log",
    "read_mapped",
    "read_mdf4",
    "write_mdf4",
]
