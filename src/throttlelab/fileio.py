"""Reading and writing files safely: input checks, output guard, atomic replacement.

The bottom layer of file input and output shared by parameters, measurements, results,
report, plots, code generation, identification and the command line. A file is written to
a temporary name in its folder and renamed into place, so a failure never leaves a partial
or truncated file, and it gets the permissions of a newly created file (0666 less the
umask), not the temporary file's 0600; a set of files (a report, a C module) is written
into a temporary folder beside its target and moved into place only when all are written.
An input must be a regular file (a FIFO would block the reader); an output path is checked
before any work starts: not one of the inputs, not a folder, its folder exists or can be
created and is writable. Standard library only.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

__all__ = [
    "InputFileError",
    "OutputPathError",
    "check_input_file",
    "check_output_path",
    "default_file_mode",
    "read_input_text",
    "replace_atomic",
    "same_file",
    "write_atomic",
    "write_files_atomic",
]


class InputFileError(ValueError):
    """An input path is missing, unreadable or not a regular file; the message names it."""


class OutputPathError(ValueError):
    """An output path cannot or must not be written; the message names the option and path."""


def check_input_file(path: str | os.PathLike[str], *, what: str = "file") -> Path:
    """``path`` as a :class:`Path` if it is an existing regular file, else InputFileError.

    A FIFO, socket or device is refused up front (reading a FIFO blocks until a writer
    comes); ``what`` names the kind of file in the message (``"parameter file"``).
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"{path}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(
            f"{path}: not a regular file (a FIFO, socket or device); a {what} is expected"
        )
    return p


def read_input_text(
    path: str | os.PathLike[str], *, what: str = "file", expected: str = "text"
) -> str:
    """The UTF-8 text of a regular input file (a leading byte-order mark removed)."""
    p = check_input_file(path, what=what)
    try:
        return p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputFileError(f"{path}: not a UTF-8 text file ({expected} expected)") from None


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file: the same resolved path, or one file under two
    names (a hard link); ``False`` where either cannot be looked at."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output_path(
    path: str | Path,
    *,
    option: str,
    inputs: Iterable[str | Path] = (),
    folder: bool = False,
    names: Sequence[str] = (),
) -> Path:
    """Check an output path before any work starts; nothing is created.

    Parameters
    ----------
    path : str or Path
        The output file (or, with ``folder``, the output folder).
    option : str, keyword-only
        The option or argument that named it, for the message (``"--out"``).
    inputs : iterable of paths, keyword-only
        The command's input files: the output (or a file ``names`` puts in the folder)
        must not be one of them.
    folder : bool, keyword-only
        Whether ``path`` is a folder to write files into.
    names : sequence of str, keyword-only
        With ``folder``: the names of the files that will be written into it.

    Raises
    ------
    OutputPathError
        The output is an input, a folder where a file is wanted (or the reverse), below a
        file, or in a folder that cannot be written.
    """
    p = Path(path)
    limit = os.pathconf(".", "PC_NAME_MAX") if hasattr(os, "pathconf") else 255
    for part in p.parts:
        if len(os.fsencode(part)) > limit:
            shown = part if len(part) <= 40 else part[:40] + "..."
            raise OutputPathError(
                f"{option}: the name {shown!r} is longer than the file "
                f"system allows ({len(os.fsencode(part))} > {limit} bytes)"
            )
    targets = [p / n for n in names] if folder else [p]
    for target in targets:
        for inp in inputs:
            if inp is not None and Path(inp).exists() and same_file(target, Path(inp)):
                raise OutputPathError(
                    f"{option}: {target} is also an input of this command; choose another output"
                )
    if folder:
        if p.exists() and not p.is_dir():
            raise OutputPathError(f"{option}: {path} exists and is not a folder")
        for target in targets:
            if target.is_dir():
                raise OutputPathError(f"{option}: {target} is a folder, a file is to be written")
    elif p.is_dir():
        raise OutputPathError(f"{option}: {path} is a folder, a file is to be written")
    elif p.exists() and not p.is_file():
        raise OutputPathError(f"{option}: {path} is not a regular file")
    base = p if folder else p.parent
    existing = next((d for d in (base, *base.parents) if d.exists()), Path("."))
    if not existing.is_dir():
        raise OutputPathError(f"{option}: cannot create {path}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option}: cannot write {path}: folder {existing} is not writable")
    return p


def write_files_atomic(
    out_dir: str | Path, write: Callable[[Path], Iterable[Path]], *, option: str = "--out"
) -> list[Path]:
    """Write a set of files into ``out_dir`` as a whole: all of them or none.

    ``write(folder)`` writes every file into the temporary ``folder`` (beside ``out_dir``,
    on the same file system) and returns their paths there. Only when it has returned are
    the files moved into ``out_dir`` (created if missing; a new folder is renamed into
    place at once). A failure leaves ``out_dir`` as it was; errors of the file system are
    raised as :class:`OutputPathError` naming ``option`` and ``out_dir``, never a
    temporary name.

    Returns
    -------
    list of Path
        The written files, in ``out_dir``, in the order ``write`` returned them.
    """
    out = Path(out_dir)
    check_output_path(out, option=option, folder=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        written = [Path(f).relative_to(tmp) for f in write(tmp)]
        for rel in written:
            if (out / rel).is_dir():
                raise OutputPathError(f"{option}: {out / rel} is a folder, a file is to be written")
        os.chmod(tmp, 0o777 & ~_umask())
        if not out.exists():
            os.rename(tmp, out)
        else:
            for rel in written:
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp / rel, out / rel)
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot write {out} ({exc.strerror})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out / rel for rel in written]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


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
