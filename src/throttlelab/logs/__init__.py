"""Log files of experiments: MDF4 (ASAM MDF 4.1, the measurement-data format of bench and
vehicle tools), written by the rig host and read by identification and validation.

Modules: :mod:`.mdf4` (write and read one time base of channels with their units and the
file's metadata; needs the ``mdf`` extra, asammdf, imported only when a file is written or
read).
"""

from __future__ import annotations

from .mdf4 import MDF4_SUFFIXES, Mdf4Error, Mdf4Log, read_mdf4, write_mdf4

__all__ = ["MDF4_SUFFIXES", "Mdf4Error", "Mdf4Log", "read_mdf4", "write_mdf4"]
