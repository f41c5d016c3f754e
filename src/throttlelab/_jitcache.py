"""Where numba caches throttlelab's compiled kernels: one folder per version of the sources.

numba's on-disk cache checks only the source file of the cached function itself, so a
kernel that inlines code from another module (the simulator inlines the plant and the
controllers) would silently load stale machine code after that other module changed.
Keying the cache folder by a hash of every source file that holds compiled code (every
module that mentions ``numba``: kernels can only inline other compiled functions) makes any
change to a kernel compile afresh, while edits to the pure-Python layers (report, CLI,
identification) keep the cache. The base folder is ``$THROTTLELAB_CACHE_DIR``, else
``$NUMBA_CACHE_DIR``, else the user cache (``$XDG_CACHE_HOME`` or ``~/.cache``) ``/throttlelab``.

Every module that defines compiled functions imports this module before its first
``@njit`` (``from . import _jitcache``), so the folder is set however the package is
imported; the package's ``__init__`` need not import numba at all.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["cache_dir"]


def _source_hash() -> str:
    root = Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        source = path.read_bytes()
        if b"numba" not in source:
            continue  # no compiled code: cannot change a kernel
        digest.update(str(path.relative_to(root)).encode())
        digest.update(source)
    return digest.hexdigest()[:16]


def _base() -> Path:
    for var in ("THROTTLELAB_CACHE_DIR", "NUMBA_CACHE_DIR"):
        if os.environ.get(var):
            return Path(os.environ[var])
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "throttlelab"


def cache_dir() -> Path | None:
    """Set numba's cache folder for this version of the sources; ``None`` if unwritable."""
    import numba

    folder = _base() / f"kernels-{_source_hash()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError:
        return None  # numba falls back to its own locations
    # numba.config sets its options from the environment at run time (no declaration)
    numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
    return folder


CACHE_DIR = cache_dir()
