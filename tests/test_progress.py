"""Progress bars of the command line: tqdm on a terminal, nothing with --quiet or off one."""

from __future__ import annotations

import subprocess
import sys

from throttlelab.cli import main
from throttlelab.cli._common import Progress


def test_bar_draws_through_tqdm_and_closes(capsys):
    bar = Progress("compare", enabled=True)
    bar(1, 3, item="pi")
    bar(3, 3, item="lsf-i")
    err = capsys.readouterr().err
    assert "compare" in err and "3/3" in err and "lsf-i" in err
    assert bar._bar is None  # closed at the end: a later run starts a fresh bar


def test_not_a_terminal_means_no_output(capsys):
    bar = Progress("montecarlo")  # pytest's captured stderr is not a terminal
    assert not bar.enabled
    bar(5, 10)
    assert capsys.readouterr().err == ""


def test_global_quiet_switches_bars_off(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert Progress("x").enabled
    try:
        assert main(["--quiet", "params"]) == 0
        assert Progress.quiet and not Progress("x").enabled
    finally:
        Progress.quiet = False
    main(["params"])
    assert not Progress.quiet


def test_parser_and_version_do_not_load_tqdm():
    code = (
        "import sys\nfrom throttlelab.cli import main\ntry:\n    main(['--version'])\n"
        "except SystemExit:\n    pass\nprint('tqdm' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("False")
