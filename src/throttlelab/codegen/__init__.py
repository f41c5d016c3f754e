"""C code generation: a self-contained C99 module for every designed controller.

The control law is not written again by hand: the numba ``init``/``step`` kernels the
simulator runs are translated from their Python source (:mod:`.translate`) and wrapped with
the parameter constants, the state struct and the fault checks (:mod:`.emit`). See
``docs/codegen.md``.

Functions
---------
generate_c(design, params, *, float32=False, name=None, margin_rad=None) -> dict[str, str]
    File name -> C text (``NAME.h``, ``NAME.c``).
write_c(design, params, out_dir, *, float32=False, name=None, margin_rad=None) -> list[Path]
    The same, written atomically to ``out_dir``.
"""

from __future__ import annotations

from .emit import FAULT_BITS, CodegenError, angle_window, generate_c, needs_current, write_c
from .translate import TranslationError, translate_function

__all__ = [
    "FAULT_BITS",
    "CodegenError",
    "TranslationError",
    "angle_window",
    "generate_c",
    "needs_current",
    "translate_function",
    "write_c",
]
