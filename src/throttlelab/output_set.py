"""All the outputs of one command, written to temporary files and moved into place together.

A command that writes several files (a fit and its report, a run's CSV and its plot, a
sweep's table and its page) must not lose earlier results when one of them cannot be
written. :class:`OutputSet` stages every output first: each file is written to a
temporary name beside its target (same folder, same file system), each folder of files
into a temporary folder beside it. Only when every output is staged are they moved into
place; should a move fail, the files already moved are put back (an existing file is kept
through a hard link made before it is replaced), so every earlier output stays exactly as
it was, byte for byte. Every target is checked against the command's inputs and against
the other targets before it is moved: an output over an input, or two outputs on one
file, is an error and nothing is written. Errors name the user's file and the option,
never a temporary name. Standard library only.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with OutputSet() as outs:
...     _ = outs.text(d / "a.txt", "one", option="--out")
>>> (d / "a.txt").read_text()
'one'
"""

from __future__ import annotations

import os
import secrets
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from .fileio import OutputPathError, default_file_mode, same_file

__all__ = ["OutputSet"]


@dataclass(frozen=True)
class _Staged:
    target: Path
    temporary: Path
    option: str


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__


class OutputSet:
    """The outputs of one command, committed all together or not at all.

    Parameters
    ----------
    inputs : iterable of path, keyword-only
        The command's input files; no output may be one of them.

    Notes
    -----
    Used as a context manager: leaving the block normally commits (:meth:`commit`),
    leaving it by an exception discards what was staged (:meth:`discard`) and re-raises.
    """

    def __init__(self, *, inputs: Iterable[str | Path | None] = ()) -> None:
        self._inputs = [Path(p) for p in inputs if p is not None]
        self._staged: list[_Staged] = []
        self._temporary_dirs: list[Path] = []
        self._created: list[Path] = []

    # ------------------------------------------------------------------ staging
    def _claim(self, target: Path, option: str) -> None:
        """Refuse a target that is an input, already staged, or a folder."""
        for inp in self._inputs:
            if inp.exists() and same_file(target, inp):
                raise OutputPathError(
                    f"{option}: {target} is also an input of this command; choose another output"
                )
        for s in self._staged:
            if s.target.resolve() == target.resolve():
                other = "" if s.option == option else f" (by {s.option})"
                raise OutputPathError(
                    f"{option}: {target} is written twice{other}; choose another output"
                )
        if target.is_dir():
            raise OutputPathError(f"{option}: {target} is a folder, a file is to be written")

    def _folder_for(self, target: Path, option: str) -> None:
        """Create the missing folders above ``target`` (removed again on failure)."""
        missing = [d for d in reversed(target.parents) if not d.exists()]
        try:
            for d in missing:
                d.mkdir()
                self._created.append(d)
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot write {target} ({_reason(exc)})") from None

    def file(self, path: str | Path, write: Callable[[Path], object], *, option: str) -> Path:
        """Stage one file: ``write(temporary_path)`` writes its whole content.

        The temporary name keeps the target's suffix (writers such as matplotlib choose
        the format by it). Returns the target path.
        """
        target = Path(path)
        self._claim(target, option)
        self._folder_for(target, option)
        try:
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tl-", suffix=target.suffix)
            os.close(fd)
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot write {target} ({_reason(exc)})") from None
        self._staged.append(_Staged(target, Path(tmp), option))
        try:
            write(Path(tmp))
            os.chmod(tmp, default_file_mode())
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot write {target} ({_reason(exc)})") from None
        return target

    def text(self, path: str | Path, text: str, *, option: str) -> Path:
        """Stage a UTF-8 text file (line endings as given)."""

        def write(tmp: Path) -> None:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)

        return self.file(path, write, option=option)

    def data(self, path: str | Path, data: bytes, *, option: str) -> Path:
        """Stage a binary file."""
        return self.file(path, lambda tmp: tmp.write_bytes(data), option=option)

    def folder(
        self, out_dir: str | Path, write: Callable[[Path], Iterable[str | Path]], *, option: str
    ) -> list[Path]:
        """Stage a set of files in ``out_dir``: ``write(folder)`` writes them into the
        temporary ``folder`` and returns their paths; returns their paths in ``out_dir``."""
        out = Path(out_dir)
        if out.exists() and not out.is_dir():
            raise OutputPathError(f"{option}: {out} exists and is not a folder")
        self._folder_for(out / "x", option)
        try:
            tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=".tl-"))
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot write {out} ({_reason(exc)})") from None
        self._temporary_dirs.append(tmp)
        try:
            written = [Path(f).resolve().relative_to(tmp.resolve()) for f in write(tmp)]
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot write {out} ({_reason(exc)})") from None
        targets = []
        for rel in written:
            target = out / rel
            self._claim(target, option)
            os.chmod(tmp / rel, default_file_mode())
            self._staged.append(_Staged(target, tmp / rel, option))
            targets.append(target)
        return targets

    # ------------------------------------------------------------------ commit
    def commit(self) -> list[Path]:
        """Move every staged file into place; on a failure restore every earlier file.

        Returns
        -------
        list of Path
            The targets, in the order they were staged.

        Raises
        ------
        OutputPathError
            A target could not be written (the message names it and its option); every
            target is then as it was before.
        """
        moved: list[tuple[Path, Path | None]] = []
        backups: list[Path] = []
        current: _Staged | None = None
        try:
            for s in self._staged:
                current = s
                s.target.parent.mkdir(parents=True, exist_ok=True)
                backup = None
                if s.target.exists():
                    backup = s.target.parent / f".tl-old-{secrets.token_hex(6)}"
                    os.link(s.target, backup)
                    backups.append(backup)
                os.replace(s.temporary, s.target)
                moved.append((s.target, backup))
        except OSError as exc:
            for target, backup in reversed(moved):
                try:
                    if backup is None:
                        target.unlink()
                    else:
                        os.replace(backup, target)
                except OSError:
                    pass
            self.discard()
            assert current is not None
            raise OutputPathError(
                f"{current.option}: cannot write {current.target} ({_reason(exc)})"
            ) from None
        finally:
            for b in backups:
                b.unlink(missing_ok=True)
        self._cleanup_temporary()
        self._created.clear()
        return [s.target for s in self._staged]

    def _cleanup_temporary(self) -> None:
        for s in self._staged:
            s.temporary.unlink(missing_ok=True)
        for d in self._temporary_dirs:
            shutil.rmtree(d, ignore_errors=True)

    def discard(self) -> None:
        """Remove every staged temporary file and the folders created for the outputs."""
        self._cleanup_temporary()
        for d in reversed(self._created):
            try:
                d.rmdir()
            except OSError:
                pass
        self._created.clear()

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
