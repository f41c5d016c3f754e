"""Translate a restricted subset of Python (the numba controller kernels) into C99.

The controller kernels (``controllers/lti.py``, ``controllers/smc.py``, ...) are written in
plain scalar arithmetic so that the very same definition can be compiled by numba and
translated to C. :func:`translate_function` reads a kernel's source
(:func:`inspect.getsource` of the numba dispatcher's ``py_func``), parses it with :mod:`ast`
and writes one C function. The subset:

* arguments: scalars (``ref``, ``angle``, ...) and 1-D arrays (``p`` read-only, ``x``
  read-write), passed as pointers; ``x.shape[0]`` and ``len(x)`` become the array length
  given by the caller;
* scalar locals of three types: ``int`` (assigned only from integer expressions: integer
  literals, ``int(...)``, loop indices, integer arithmetic), ``bool`` (comparisons, boolean
  operators) and real (everything else; ``double``, or ``float`` in float32 mode);
* arithmetic ``+ - * /`` (``/`` is true division, also on integers), integer ``//`` and ``%``
  (Python floor semantics), ``**`` on reals (``pow``), unary ``- + not``, comparisons
  (chained too), ``and``/``or`` on booleans, conditional expressions;
* ``if``/``elif``/``else``, ``for ... in range(...)`` (start, stop and a constant step;
  bounds evaluated once, the index keeps Python's value after the loop), ``break``,
  ``continue``, ``pass``, ``return``; docstrings are skipped;
* calls: ``abs``, ``min``, ``max`` (Python's argument order and NaN behaviour), ``int``,
  ``float``, ``math.sin cos tan exp log sqrt fabs floor ceil atan2 tanh pow copysign isnan
  isinf isfinite``; ``math.pi`` and ``math.e``;
* module-level ``int``/``float`` constants of the kernel's module, inlined as literals.

Kernels made of several functions (the plant) may also use 2-D array arguments, calls of
functions translated before and tuple results where the caller declares them
(:mod:`.calls`). Anything else (while loops, other tuples, lists, slices, negative constant
indices, attribute access, calls of other functions, strings, globals of other types, ...)
raises
:class:`TranslationError` naming the function, the source line and the construct.

The C function declares every local at its top, initialised to zero (Python's function
scope; no uninitialised reads), and parenthesises every operation, so the evaluation
order, and with it the floating-point rounding, is that of the Python source.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .calls import Callee, KernelTranslator, Returns
from .cbase import (
    REAL,
    ArgSpec,
    TranslatedFunction,
    TranslationError,
    c_real_literal,
    helper_definitions,
)

__all__ = [
    "ArgSpec",
    "Callee",
    "TranslationError",
    "TranslatedFunction",
    "c_real_literal",
    "helper_definitions",
    "translate_function",
]


def translate_function(
    func: Callable[..., Any],
    *,
    c_name: str,
    args: Mapping[str, ArgSpec],
    returns: Returns = REAL,
    float32: bool = False,
    real_ctype: str | None = None,
    callees: Mapping[Any, Callee] | None = None,
) -> TranslatedFunction:
    """Translate one kernel function into a static C99 function.

    Parameters
    ----------
    func : callable
        A plain Python function or a numba dispatcher (its ``py_func`` is read).
    c_name : str
        Name of the C function.
    args : mapping of str to ArgSpec
        Every Python argument by name: scalar or array, and the C length of arrays.
    returns : {"real", "int", None} or tuple of {"real", "int", "bool"}
        Return type (None: ``void``; a tuple: out pointers, see :mod:`.calls`).
    float32 : bool
        Use ``float`` (and the ``f`` math functions and literals) for reals.
    real_ctype : str, optional
        C name of the real type (a typedef of ``double`` or ``float``); default the type.
    callees : mapping of function to Callee, optional
        Functions translated before that this one may call (:mod:`.calls`).

    Returns
    -------
    TranslatedFunction
        The C text and the helper functions it needs (:func:`helper_definitions`).

    Raises
    ------
    TranslationError
        The function uses something outside the subset (see the module docstring).
    """
    tr = KernelTranslator(func, c_name, args, float32, returns, real_ctype)  # type: ignore[arg-type]
    tr.callees = dict(callees or {})
    return tr.translate()
