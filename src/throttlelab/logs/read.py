"""The readers by file suffix, behind one :class:`~.base.LogReader` protocol.

:func:`read_log` picks the reader of a file by its suffix (:data:`READERS`) and returns a
:class:`~.base.RawLog`; each reader's module (and the library it needs: asammdf, scipy's
MATLAB reader or h5py, python-can and cantools) is imported only when a file of its kind
is read. Standard library only.
"""

from __future__ import annotations

import importlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from .base import LogError, LogReader, RawLog, ReadOptions

__all__ = [
    "LOG_SUFFIXES",
    "READERS",
    "FOLDER_SUFFIXES",
    "FolderListing",
    "ReaderEntry",
    "folder_files",
    "read_log",
    "reader_for",
]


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
#: The files a folder of measurements stands for (CSV, Parquet, MDF4).
FOLDER_SUFFIXES = (".csv", ".parquet", ".pq", ".mf4", ".mdf")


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


@dataclass(frozen=True)
class FolderListing:
    """The files a folder of logs stands for, and the entries of its kinds left out.

    Attributes
    ----------
    files : tuple of Path
        Regular files (or links to them) with one of the suffixes, sorted by name.
    skipped : tuple of (Path, str)
        Entries with one of the suffixes that are no file to read, each with the reason
        (a FIFO, a socket, a device, a dangling link, a folder).
    """

    files: tuple[Path, ...]
    skipped: tuple[tuple[Path, str], ...]

    def skipped_text(self) -> str:
        """The skipped entries in words (empty when none): ``a.csv (a FIFO), ...``."""
        return ", ".join(f"{p.name} ({why})" for p, why in self.skipped)


def _not_a_file(path: Path) -> str | None:
    """Why ``path`` is no regular file to read (None when it is one, or a link to one)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if path.is_symlink():
            return f"a dangling link to {os.readlink(path)}"
        return "gone while listed"
    except OSError as exc:
        return f"cannot be examined: {exc.strerror or exc}"
    if stat.S_ISREG(mode):
        return None
    kinds = (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    )
    return next((text for test, text in kinds if test(mode)), "not a regular file")


def folder_files(folder: str | Path, suffixes: tuple[str, ...]) -> FolderListing:
    """The files of ``folder`` with one of ``suffixes`` (lower case, with the dot).

    Not its sub-folders; an entry with such a suffix that is not a regular file (a FIFO,
    a dangling link, a socket, a device, a folder named ``x.csv``) is never opened and is
    listed in :attr:`FolderListing.skipped`, so that the good files are read beside it.
    Standard library only.
    """
    folder = Path(folder)
    files, skipped = [], []
    for entry in sorted(folder.iterdir()):
        if entry.suffix.lower() not in suffixes:
            continue
        why = _not_a_file(entry)
        if why is None:
            files.append(entry)
        else:
            skipped.append((entry, why))
    return FolderListing(tuple(files), tuple(skipped))
