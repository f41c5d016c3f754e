"""The readers by file suffix, behind one :class:`~.base.LogReader` protocol.

:func:`read_log` picks the reader of a file by its suffix (:data:`READERS`) and returns a
:class:`~.base.RawLog`; each reader's module (and the library it needs: asammdf, scipy's
MATLAB reader or h5py, python-can and cantools) is imported only when a file of its kind
is read. Standard library only.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from .base import LogError, LogReader, RawLog, ReadOptions

__all__ = ["LOG_SUFFIXES", "READERS", "ReaderEntry", "read_log", "reader_for"]


@dataclass(frozen=True)
class ReaderEntry:
    """A format: its name, suffixes and the reader (``module:function`` in this package).

    Attributes
    ----------
    kind : str
        The format's name in messages.
    suffixes : tuple of str
        File name endings (lower case, with the dot).
    target : str
        ``module:function`` of a :class:`~.base.LogReader` in :mod:`throttlelab.logs`.
    """

    kind: str
    suffixes: tuple[str, ...]
    target: str

    def reader(self) -> LogReader:
        """The reader function (its module imported now)."""
        module, name = self.target.split(":")
        return getattr(importlib.import_module(f"{__package__}.{module}"), name)


#: Every format read.
READERS = (
    ReaderEntry("MDF4", (".mf4", ".mdf"), "mdf_log:read_mdf_log"),
    ReaderEntry("MATLAB", (".mat",), "mat:read_mat"),
    ReaderEntry("CAN trace", (".asc", ".blf"), "can_trace:read_can_trace"),
    ReaderEntry("Parquet", (".parquet", ".pq"), "table:read_parquet_log"),
    ReaderEntry("CSV", (".csv", ".txt", ".tsv"), "table:read_csv_log"),
)
#: Every suffix read.
LOG_SUFFIXES = tuple(s for r in READERS for s in r.suffixes)


def reader_for(path: str | Path) -> ReaderEntry:
    """The format of ``path`` by its suffix; an unknown suffix is read as CSV."""
    suffix = Path(path).suffix.lower()
    return next((r for r in READERS if suffix in r.suffixes), READERS[-1])


def read_log(path: str | Path, options: ReadOptions | None = None) -> RawLog:
    """Read a log file of any format in :data:`READERS`.

    Parameters
    ----------
    path : str or Path
        The file.
    options : ReadOptions, optional
        The DBC of a CAN trace, the time vector's name, the channels needed.

    Raises
    ------
    LogError
        The file cannot be read (the message names it and the problem) or the reader's
        library is missing (the message names the extra to install).
    """
    from ..fileio import InputFileError, check_input_file

    path = Path(path)
    entry = reader_for(path)
    try:
        check_input_file(path, what=f"{entry.kind} file")
    except InputFileError as exc:
        raise LogError(str(exc)) from None
    return entry.reader()(path, options or ReadOptions())
