"""``python -m throttlelab``: the command line."""

from .cli import main

raise SystemExit(main())
