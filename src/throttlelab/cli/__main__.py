"""``python -m throttlelab.cli``: the command line."""

from . import run

raise SystemExit(run())
