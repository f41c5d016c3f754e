"""``python -m throttlelab``: the command line."""

from .cli import run

raise SystemExit(run())
