"""The command line called in-process by the tests, and its one-line user error.

``cli`` runs :func:`throttlelab.cli.main` with pytest's ``capsys`` and returns the exit
code with what was printed; ``one_line_error`` asserts the CLI's contract for a user
error: exit 2, nothing on stdout, one ``throttlelab: error:`` line on stderr holding
every needle, no traceback.
"""

from __future__ import annotations

from throttlelab.cli import main

__all__ = ["cli", "one_line_error"]


def cli(capsys, *argv) -> tuple[int, str, str]:
    """``main(argv)`` (each argument as ``str``): ``(exit code, stdout, stderr)``."""
    rc = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(capsys, *argv, needles=()) -> str:
    """The single error line of ``argv`` (exit 2, no traceback), holding every needle."""
    rc, out, err = cli(capsys, *argv)
    assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("throttlelab: error: ")
    for n in needles:
        assert n in err, (n, err)
    return err
