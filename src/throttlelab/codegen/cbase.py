"""The C side of the kernel translator: value types, reserved names, literals, helpers.

Shared by the expression translator (:mod:`.expressions`), the statement and function
translator (:mod:`.statements`) and the emitter (:mod:`.emit`).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field

__all__ = [
    "BINOPS",
    "BOOL",
    "CMPOPS",
    "C_RESERVED",
    "MATH_CONSTS",
    "MATH_FUNCS",
    "INT",
    "REAL",
    "ArgSpec",
    "TranslatedFunction",
    "TranslationError",
    "c_real_literal",
    "helper_definitions",
    "join_types",
]

INT, REAL, BOOL = "int", "real", "bool"

#: C99 keywords and names of <math.h>/<stdint.h> that a Python local must not take.
C_RESERVED = frozenset(
    """auto break case char const continue default do double else enum extern float for goto
    if inline int long register restrict return short signed sizeof static struct switch
    typedef union unsigned void volatile while _Bool _Complex _Imaginary bool true false
    sin cos tan exp log sqrt fabs floor ceil atan2 tanh pow copysign isnan isinf isfinite
    sinf cosf tanf expf logf sqrtf fabsf floorf ceilf atan2f tanhf powf copysignf
    NAN INFINITY HUGE_VAL j0 j1 jn y0 y1 yn gamma main""".split()
)

#: math functions: name -> (number of arguments, result type, C name)
MATH_FUNCS: dict[str, tuple[int, str, str]] = {
    "sin": (1, REAL, "sin"),
    "cos": (1, REAL, "cos"),
    "tan": (1, REAL, "tan"),
    "exp": (1, REAL, "exp"),
    "log": (1, REAL, "log"),
    "sqrt": (1, REAL, "sqrt"),
    "fabs": (1, REAL, "fabs"),
    "floor": (1, REAL, "floor"),
    "ceil": (1, REAL, "ceil"),
    "tanh": (1, REAL, "tanh"),
    "atan2": (2, REAL, "atan2"),
    "pow": (2, REAL, "pow"),
    "copysign": (2, REAL, "copysign"),
    "isnan": (1, BOOL, "isnan"),
    "isinf": (1, BOOL, "isinf"),
    "isfinite": (1, BOOL, "isfinite"),
}
MATH_CONSTS = {"pi": math.pi, "e": math.e}

BINOPS = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.Pow: "**",
}
CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class TranslationError(ValueError):
    """A kernel uses Python outside the translatable subset (names function, line, construct)."""


@dataclass(frozen=True)
class ArgSpec:
    """How one Python argument appears in C.

    Attributes
    ----------
    kind : {"real", "int", "array", "array_rw", "cal"}
        A scalar, a read-only array (``const real *``), a writable array (``real *``), or
        a read-only array that is a global object read in place (``cal``: no C
        parameter; every read of an entry is ``source[index]``, e.g. a volatile read of
        a calibration struct's member, unless the index is a constant in ``fixed``).
    length : str or None
        C expression of the array length (for ``a.shape[0]`` and ``len(a)``).
    cols : str or None
        For a 2-D array (row-major, ``a[row, col]``): C expression of its number of
        columns; ``None``: the array is 1-D.
    source : str or None
        For ``cal``: the C expression of the array (``NAME_cal.p``).
    fixed : tuple of (int, str)
        For ``cal``: entries taken as compile-time constants, ``(index, C constant)``: a
        read whose index is an integer constant of the source (a literal, a module
        constant, or arithmetic of those) and one of these is that constant, not a read.
    """

    kind: str
    length: str | None = None
    cols: str | None = None
    source: str | None = None
    fixed: tuple[tuple[int, str], ...] = ()


@dataclass
class TranslatedFunction:
    """The C text of one translated function and what it needs from its surroundings.

    Attributes
    ----------
    name : str
        C name.
    text : str
        The C definition (``static`` function).
    helpers : set of str
        Helper functions it calls (``min``, ``max``, ``iabs``, ``ifloordiv``, ``imod``),
        to be defined before it by the emitter with :func:`helper_definitions`.
    source : str
        Qualified name of the Python function it came from.
    """

    name: str
    text: str
    helpers: set[str] = field(default_factory=set)
    source: str = ""


def c_real_literal(value: float, float32: bool) -> str:
    """A C literal for ``value`` that reads back exactly (the float32 rounding in float32 mode).

    Raises
    ------
    TranslationError
        For infinities and NaN.
    """
    value = float(value)
    if not math.isfinite(value):
        raise TranslationError(f"non-finite constant {value!r} cannot be a C literal")
    if float32:
        import numpy as np

        text = str(np.float32(value))
    else:
        text = repr(value)
    if not any(c in text for c in ".eE"):
        text += ".0"
    return text + ("f" if float32 else "")


def helper_definitions(helpers: set[str], real: str) -> str:
    """C definitions of the helper functions named in ``helpers`` (see TranslatedFunction)."""
    out = []
    if "min" in helpers:
        out.append(
            f"/* Python min(a, b): b if b < a else a (NaN order as in Python) */\n"
            f"static {real} tl_min({real} a, {real} b) {{ return (b < a) ? b : a; }}"
        )
    if "max" in helpers:
        out.append(
            f"/* Python max(a, b): b if b > a else a (NaN order as in Python) */\n"
            f"static {real} tl_max({real} a, {real} b) {{ return (b > a) ? b : a; }}"
        )
    if "imin" in helpers:
        out.append("static int tl_imin(int a, int b) { return (b < a) ? b : a; }")
    if "imax" in helpers:
        out.append("static int tl_imax(int a, int b) { return (b > a) ? b : a; }")
    if "iabs" in helpers:
        out.append("static int tl_iabs(int a) { return (a < 0) ? -a : a; }")
    if "ifloordiv" in helpers:
        out.append(
            "/* Python a // b on integers (floor division) */\n"
            "static int tl_ifloordiv(int a, int b)\n{\n    int q = a / b;\n"
            "    if ((a % b != 0) && ((a < 0) != (b < 0))) {\n        q = q - 1;\n    }\n"
            "    return q;\n}"
        )
    if "imod" in helpers:
        out.append(
            "/* Python a % b on integers (result has the sign of b) */\n"
            "static int tl_imod(int a, int b)\n{\n    int r = a % b;\n"
            "    if ((r != 0) && ((r < 0) != (b < 0))) {\n        r = r + b;\n    }\n"
            "    return r;\n}"
        )
    return "\n\n".join(out)


def join_types(a: str, b: str) -> str:
    """The type of a value that may be of type ``a`` or ``b`` (int and real give real)."""
    if a == b:
        return a
    if BOOL in (a, b):
        raise ValueError("bool mixed with a number")
    return REAL
