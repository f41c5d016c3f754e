"""``python -m throttlelab.cli``: the command line."""

from . import main

raise SystemExit(main())
