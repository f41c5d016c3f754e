"""The command line of docs/make_screenshots.py (the script itself is not run here: it takes
minutes; its screenshots are checked by eye when they are regenerated)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "make_screenshots.py"


def _module():
    spec = importlib.util.spec_from_file_location("make_screenshots", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_help_runs_and_names_the_options():
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    for option in ("--only", "--out", "--n", "--controllers", "--report"):
        assert option in done.stdout


@pytest.mark.parametrize("argv, word", [(["--only", "plots"], "--only"), (["--n", "0"], "--n")])
def test_bad_options_are_refused_naming_the_option(argv, word, capsys):
    with pytest.raises(SystemExit) as exit_:
        _module().parse_args(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert word in err and "Traceback" not in err


def test_defaults_are_the_readme_command_and_docs_figures():
    args = _module().parse_args([])
    assert args.only is None and args.n is None and args.controllers is None
    assert Path(args.out) == SCRIPT.parent / "figures"
    assert _module().parse_args(["--only", "studio"]).only == "studio"
