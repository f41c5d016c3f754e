"""Writing files safely: atomic replacement and the usual permissions.

The bottom layer of file output shared by results, report, plots, code generation,
identification and the command line. A file is written to a temporary name in its
folder and renamed into place, so a failure never leaves a partial or truncated file,
and it gets the permissions of a newly created file (0666 less the umask), not the
temporary file's 0600. Standard library only.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["default_file_mode", "replace_atomic", "write_atomic"]


def default_file_mode() -> int:
    """Permissions of a newly created file under the current umask (0666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def replace_atomic(
    path: str | Path, write: Callable[[Path], None], *, suffix: str = ".tmp"
) -> None:
    """Create ``path`` through ``write(temporary_path)``, then rename it into place.

    Parameters
    ----------
    path : str or Path
        The final file; its folder must exist.
    write : callable
        Writes the whole content to the temporary path it is given (an empty file
        already exists there).
    suffix : str, keyword-only
        Suffix of the temporary name (some writers choose the format by it, e.g. ``.png``).

    Notes
    -----
    On any exception the temporary file is removed and the exception propagates;
    an existing ``path`` is then left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, text: str, *, newline: str = "") -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file, so no partial file is left.

    ``newline`` is passed to :func:`open` (default ``""``: line endings written as given).
    The file gets the usual permissions (0666 less the umask), not the temporary file's 0600.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline=newline) as fh:
            fh.write(text)

    replace_atomic(path, write)
