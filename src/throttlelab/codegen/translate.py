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

Anything else (while loops, tuples, lists, slices, negative constant indices, attribute
access, calls of other functions, strings, globals of other types, ...) raises
:class:`TranslationError` naming the function, the source line and the construct.

The C function declares every local at its top, initialised to zero (Python's function
scope; no uninitialised reads), and parenthesises every operation, so the evaluation
order, and with it the floating-point rounding, is that of the Python source.
"""

from __future__ import annotations

import ast
import inspect
import keyword
import math
import textwrap
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "ArgSpec",
    "TranslationError",
    "TranslatedFunction",
    "c_real_literal",
    "translate_function",
]

INT, REAL, BOOL = "int", "real", "bool"

#: C99 keywords and names of <math.h>/<stdint.h> that a Python local must not take.
_C_RESERVED = frozenset(
    """auto break case char const continue default do double else enum extern float for goto
    if inline int long register restrict return short signed sizeof static struct switch
    typedef union unsigned void volatile while _Bool _Complex _Imaginary bool true false
    sin cos tan exp log sqrt fabs floor ceil atan2 tanh pow copysign isnan isinf isfinite
    sinf cosf tanf expf logf sqrtf fabsf floorf ceilf atan2f tanhf powf copysignf
    NAN INFINITY HUGE_VAL j0 j1 jn y0 y1 yn gamma main""".split()
)

#: math functions: name -> (number of arguments, result type, C name)
_MATH_FUNCS: dict[str, tuple[int, str, str]] = {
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
_MATH_CONSTS = {"pi": math.pi, "e": math.e}

_BINOPS = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.Pow: "**",
}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}


class TranslationError(ValueError):
    """A kernel uses Python outside the translatable subset (names function, line, construct)."""


@dataclass(frozen=True)
class ArgSpec:
    """How one Python argument appears in C.

    Attributes
    ----------
    kind : {"real", "int", "array", "array_rw"}
        A scalar, a read-only array (``const real *``) or a writable array (``real *``).
    length : str or None
        C expression of the array length (for ``a.shape[0]`` and ``len(a)``).
    """

    kind: str
    length: str | None = None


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


def _join(a: str, b: str) -> str:
    if a == b:
        return a
    if BOOL in (a, b):
        raise ValueError("bool mixed with a number")
    return REAL


class _Translator:
    def __init__(
        self,
        func: Callable[..., Any],
        c_name: str,
        args: Mapping[str, ArgSpec],
        float32: bool,
        returns: str | None,
        real_ctype: str | None,
    ) -> None:
        self.py = getattr(func, "py_func", func)
        self.qualname = f"{self.py.__module__}.{self.py.__qualname__}"
        self.c_name = c_name
        self.argspecs = dict(args)
        self.float32 = float32
        self.real = real_ctype or ("float" if float32 else "double")
        self.returns = returns
        self.globals = self.py.__globals__
        self.helpers: set[str] = set()
        self.types: dict[str, str] = {}
        self.tmp_count = 0
        try:
            source = textwrap.dedent(inspect.getsource(self.py))
        except (OSError, TypeError) as exc:
            raise TranslationError(f"{self.qualname}: source not available ({exc})") from None
        _, self.first_line = inspect.getsourcelines(self.py)
        tree = ast.parse(source)
        fdefs = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
        if len(fdefs) != 1:
            raise TranslationError(f"{self.qualname}: expected one function definition")
        self.fdef = fdefs[0]
        self.source_lines = source.splitlines()

    # ---------------------------------------------------------------- errors
    def fail(self, node: ast.AST, what: str) -> TranslationError:
        line = getattr(node, "lineno", 1)
        text = self.source_lines[line - 1].strip() if line - 1 < len(self.source_lines) else ""
        return TranslationError(
            f"{self.qualname} (line {line + self.first_line - 1}): {what} is outside the "
            f"translatable subset: {text!r}"
        )

    # ---------------------------------------------------------------- names
    def c_ident(self, name: str, node: ast.AST) -> str:
        if name.startswith("tl_"):
            raise self.fail(node, f"the name {name!r} (prefix tl_ is reserved)")
        return name + "_" if name in _C_RESERVED or keyword.iskeyword(name) else name

    def global_value(self, name: str, node: ast.AST) -> Any:
        if name not in self.globals:
            raise self.fail(node, f"the unknown name {name!r}")
        value = self.globals[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(node, f"the global {name!r} of type {type(value).__name__}")
        return value

    def is_math(self, node: ast.AST) -> bool:
        return (
            isinstance(node, ast.Name)
            and node.id not in self.types
            and node.id not in self.argspecs
            and self.globals.get(node.id) is math
        )

    # ---------------------------------------------------------------- type inference
    def infer_locals(self) -> None:
        """Fixed-point type inference of every assigned local."""
        assigned: list[tuple[str, ast.AST | None, ast.AST]] = []
        for node in ast.walk(self.fdef):
            if isinstance(node, ast.Assign):
                for tgt in node.targets:
                    if isinstance(tgt, ast.Name):
                        assigned.append((tgt.id, node.value, node))
            elif isinstance(node, ast.AugAssign) and isinstance(node.target, ast.Name):
                value = ast.copy_location(ast.BinOp(node.target, node.op, node.value), node)
                assigned.append((node.target.id, value, node))
            elif isinstance(node, ast.For) and isinstance(node.target, ast.Name):
                assigned.append((node.target.id, None, node))
        for name, _, node in assigned:
            if name in self.argspecs:
                spec = self.argspecs[name]
                if spec.kind in ("array", "array_rw"):
                    raise self.fail(node, f"rebinding the array argument {name!r}")
        local_names = {n for n, _, _ in assigned if n not in self.argspecs}
        # start from int for everything (the narrowest) and widen to a fixed point
        for _ in range(len(local_names) + 2):
            changed = False
            for name, value, node in assigned:
                if name in self.argspecs:
                    continue
                if value is None:
                    typ = INT
                else:
                    try:
                        typ = self.expr_type(value, provisional=local_names)
                    except _Unknown:
                        continue
                old = self.types.get(name)
                try:
                    new = typ if old is None else _join(old, typ)
                except ValueError:
                    raise self.fail(node, f"mixing bool and numbers in {name!r}") from None
                if new != old:
                    self.types[name] = new
                    changed = True
            if not changed:
                break
        missing = local_names - set(self.types)
        if missing:
            name = sorted(missing)[0]
            node = next(n for nm, _, n in assigned if nm == name)
            raise self.fail(node, f"the type of {name!r} (it depends only on itself)")
        # loop indices must stay integers
        for node in ast.walk(self.fdef):
            if isinstance(node, ast.For) and isinstance(node.target, ast.Name):
                if self.types.get(node.target.id) != INT:
                    raise self.fail(node, f"the loop index {node.target.id!r} assigned a real")

    def arg_type(self, name: str) -> str:
        kind = self.argspecs[name].kind
        return {"real": REAL, "int": INT}.get(kind, "array")

    def expr_type(self, node: ast.AST, provisional: set[str] | None = None) -> str:
        et = lambda n: self.expr_type(n, provisional)  # noqa: E731
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return BOOL
            if isinstance(node.value, int):
                return INT
            if isinstance(node.value, float):
                return REAL
            raise self.fail(node, f"the constant {node.value!r}")
        if isinstance(node, ast.Name):
            if node.id in self.argspecs:
                t = self.arg_type(node.id)
                if t == "array":
                    raise self.fail(node, f"the array {node.id!r} used as a scalar")
                return t
            if node.id in self.types:
                return self.types[node.id]
            if provisional is not None and node.id in provisional:
                raise _Unknown
            value = self.global_value(node.id, node)
            return INT if isinstance(value, int) else REAL
        if isinstance(node, ast.Subscript):
            if self._is_shape(node):
                return INT
            self._array_name(node)
            if et(node.slice) != INT:
                raise self.fail(node, "a non-integer index")
            return REAL
        if isinstance(node, ast.Attribute):
            if self.is_math(node.value) and node.attr in _MATH_CONSTS:
                return REAL
            raise self.fail(node, f"the attribute {node.attr!r}")
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                raise self.fail(node, f"the operator {type(node.op).__name__}")
            a, b = et(node.left), et(node.right)
            if BOOL in (a, b):
                raise self.fail(node, "arithmetic on a bool")
            if op == "/":
                return REAL
            if op in ("//", "%"):
                if a == b == INT:
                    return INT
                raise self.fail(node, f"{op!r} on reals")
            if op == "**":
                if a == b == INT:
                    raise self.fail(node, "'**' on integers")
                return REAL
            return INT if a == b == INT else REAL
        if isinstance(node, ast.UnaryOp):
            t = et(node.operand)
            if isinstance(node.op, ast.Not):
                return BOOL
            if isinstance(node.op, ast.USub | ast.UAdd):
                if t == BOOL:
                    raise self.fail(node, "a sign on a bool")
                return t
            raise self.fail(node, f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.BoolOp):
            for v in node.values:
                if et(v) != BOOL:
                    raise self.fail(
                        node,
                        "'and'/'or' on a non-bool operand (Python would return the operand itself)",
                    )
            return BOOL
        if isinstance(node, ast.Compare):
            for op in node.ops:
                if type(op) not in _CMPOPS:
                    raise self.fail(node, f"the comparison {type(op).__name__}")
            for v in [node.left, *node.comparators]:
                if et(v) == BOOL:
                    raise self.fail(node, "a comparison of bools")
            return BOOL
        if isinstance(node, ast.IfExp):
            et(node.test)
            try:
                return _join(et(node.body), et(node.orelse))
            except ValueError:
                raise self.fail(node, "a conditional mixing bool and numbers") from None
        if isinstance(node, ast.Call):
            return self.call_type(node, et)
        raise self.fail(node, f"the expression {type(node).__name__}")

    def call_type(self, node: ast.Call, et: Callable[[ast.AST], str]) -> str:
        if node.keywords:
            raise self.fail(node, "keyword arguments")
        fn = node.func
        if isinstance(fn, ast.Attribute) and self.is_math(fn.value):
            if fn.attr not in _MATH_FUNCS:
                raise self.fail(node, f"math.{fn.attr}")
            nargs, rtype, _ = _MATH_FUNCS[fn.attr]
            if len(node.args) != nargs:
                raise self.fail(node, f"math.{fn.attr} with {len(node.args)} arguments")
            for a in node.args:
                if et(a) == BOOL:
                    raise self.fail(node, "a bool argument")
            return rtype
        if isinstance(fn, ast.Name) and fn.id not in self.types and fn.id not in self.argspecs:
            types = [et(a) for a in node.args]
            if BOOL in types:
                raise self.fail(node, "a bool argument")
            if fn.id in ("int", "float", "abs") and len(node.args) != 1:
                raise self.fail(node, f"{fn.id}() with {len(node.args)} arguments")
            if fn.id == "int":
                return INT
            if fn.id == "float":
                return REAL
            if fn.id == "abs":
                return types[0]
            if fn.id in ("min", "max"):
                if len(node.args) < 2:
                    raise self.fail(node, f"{fn.id}() of fewer than two scalars")
                return INT if all(t == INT for t in types) else REAL
            if fn.id == "len" and len(node.args) == 1:
                return INT
        raise self.fail(node, "a call of anything but abs/min/max/int/float/math functions")

    # ---------------------------------------------------------------- expressions
    def _is_shape(self, node: ast.Subscript) -> bool:
        v = node.value
        if isinstance(v, ast.Attribute) and v.attr == "shape":
            if not (isinstance(v.value, ast.Name) and v.value.id in self.argspecs):
                raise self.fail(node, "'.shape' of anything but an array argument")
            if not (isinstance(node.slice, ast.Constant) and node.slice.value == 0):
                raise self.fail(node, "a shape entry other than shape[0] (arrays are 1-D)")
            return True
        return False

    def _array_name(self, node: ast.Subscript) -> str:
        v = node.value
        if not (
            isinstance(v, ast.Name)
            and v.id in self.argspecs
            and self.argspecs[v.id].kind in ("array", "array_rw")
        ):
            raise self.fail(node, "indexing anything but an array argument")
        if isinstance(node.slice, ast.Slice | ast.Tuple):
            raise self.fail(node, "a slice or multi-dimensional index")
        sl = node.slice
        if isinstance(sl, ast.UnaryOp) and isinstance(sl.op, ast.USub):
            raise self.fail(node, "a negative index")
        if isinstance(sl, ast.Constant) and isinstance(sl.value, int) and sl.value < 0:
            raise self.fail(node, "a negative index")
        return v.id

    def _length(self, name: str, node: ast.AST) -> str:
        length = self.argspecs[name].length
        if length is None:
            raise self.fail(node, f"the length of {name!r} (not given to the translator)")
        return length

    def as_real(self, node: ast.AST) -> str:
        text = self.expr(node)
        return f"(({self.real}){text})" if self.expr_type(node) == INT else text

    def expr(self, node: ast.AST) -> str:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return "1" if node.value else "0"
            if isinstance(node.value, int):
                return self.int_literal(node.value, node)
            return c_real_literal(node.value, self.float32)
        if isinstance(node, ast.Name):
            if node.id in self.argspecs or node.id in self.types:
                return self.c_ident(node.id, node)
            value = self.global_value(node.id, node)
            if isinstance(value, int):
                return self.int_literal(value, node)
            return c_real_literal(value, self.float32)
        if isinstance(node, ast.Subscript):
            if self._is_shape(node):
                return self._length(node.value.value.id, node)  # type: ignore[attr-defined]
            name = self._array_name(node)
            return f"{self.c_ident(name, node)}[{self.expr(node.slice)}]"
        if isinstance(node, ast.Attribute):
            self.expr_type(node)
            return c_real_literal(_MATH_CONSTS[node.attr], self.float32)
        if isinstance(node, ast.BinOp):
            typ = self.expr_type(node)
            op = _BINOPS[type(node.op)]
            if op == "/":
                return f"({self.as_real(node.left)} / {self.as_real(node.right)})"
            left, right = self.expr(node.left), self.expr(node.right)
            if op == "//":
                self.helpers.add("ifloordiv")
                return f"tl_ifloordiv({left}, {right})"
            if op == "%":
                self.helpers.add("imod")
                return f"tl_imod({left}, {right})"
            if op == "**":
                return (
                    f"{self.math_name('pow')}({self.as_real(node.left)}, "
                    f"{self.as_real(node.right)})"
                )
            del typ
            return f"({left} {op} {right})"
        if isinstance(node, ast.UnaryOp):
            self.expr_type(node)
            operand = self.expr(node.operand)
            if isinstance(node.op, ast.Not):
                return f"(!{operand})"
            return f"(-{operand})" if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BoolOp):
            self.expr_type(node)
            op = " && " if isinstance(node.op, ast.And) else " || "
            return "(" + op.join(self.expr(v) for v in node.values) + ")"
        if isinstance(node, ast.Compare):
            self.expr_type(node)
            parts = []
            left = node.left
            for op, right in zip(node.ops, node.comparators, strict=True):
                parts.append(f"({self.expr(left)} {_CMPOPS[type(op)]} {self.expr(right)})")
                left = right
            return parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")"
        if isinstance(node, ast.IfExp):
            typ = self.expr_type(node)
            conv = self.as_real if typ == REAL else self.expr
            return f"({self.expr(node.test)} ? {conv(node.body)} : {conv(node.orelse)})"
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(node, f"the expression {type(node).__name__}")

    def math_name(self, name: str) -> str:
        base = _MATH_FUNCS[name][2]
        if self.float32 and not base.startswith("is"):
            return base + "f"
        return base

    def call(self, node: ast.Call) -> str:
        typ = self.expr_type(node)
        fn = node.func
        if isinstance(fn, ast.Attribute):
            args = ", ".join(self.as_real(a) for a in node.args)
            text = f"{self.math_name(fn.attr)}({args})"
            return f"({text} != 0)" if _MATH_FUNCS[fn.attr][1] == BOOL else text
        assert isinstance(fn, ast.Name)
        if fn.id == "int":
            return f"((int){self.expr(node.args[0])})"
        if fn.id == "float":
            return self.as_real(node.args[0])
        if fn.id == "len":
            name = node.args[0]
            if not (isinstance(name, ast.Name) and name.id in self.argspecs):
                raise self.fail(node, "len() of anything but an array argument")
            return self._length(name.id, node)
        if fn.id == "abs":
            if typ == INT:
                self.helpers.add("iabs")
                return f"tl_iabs({self.expr(node.args[0])})"
            return f"{self.math_name('fabs')}({self.expr(node.args[0])})"
        # min / max: Python reduces left to right, keeping the accumulator unless the next
        # argument is strictly smaller (larger)
        helper = ("i" if typ == INT else "") + fn.id
        self.helpers.add(helper)
        conv = self.expr if typ == INT else self.as_real
        acc = conv(node.args[0])
        for a in node.args[1:]:
            acc = f"tl_{helper}({acc}, {conv(a)})"
        return acc

    def int_literal(self, value: int, node: ast.AST) -> str:
        if not -(2**31) < value < 2**31:
            raise self.fail(node, f"the integer {value} (outside 32-bit int)")
        return str(value)

    def cond(self, node: ast.AST) -> str:
        """A condition (Python truthiness: C's is the same for numbers and bools)."""
        self.expr_type(node)
        return self.expr(node)

    # ---------------------------------------------------------------- statements
    def assign_value(self, target_type: str, value: ast.AST) -> str:
        vt = self.expr_type(value)
        if target_type == REAL and vt == INT:
            return self.as_real(value)
        if target_type == INT and vt == REAL:
            raise self.fail(value, "assigning a real to an integer")
        return self.expr(value)

    def target(self, tgt: ast.AST) -> tuple[str, str]:
        if isinstance(tgt, ast.Name):
            if tgt.id in self.argspecs:
                kind = self.argspecs[tgt.id].kind
                if kind in ("array", "array_rw"):
                    raise self.fail(tgt, f"rebinding the array argument {tgt.id!r}")
                return self.c_ident(tgt.id, tgt), self.arg_type(tgt.id)
            return self.c_ident(tgt.id, tgt), self.types[tgt.id]
        if isinstance(tgt, ast.Subscript):
            name = self._array_name(tgt)
            if self.argspecs[name].kind != "array_rw":
                raise self.fail(tgt, f"writing to the read-only array {name!r}")
            if self.expr_type(tgt.slice) != INT:
                raise self.fail(tgt, "a non-integer index")
            return f"{self.c_ident(name, tgt)}[{self.expr(tgt.slice)}]", REAL
        raise self.fail(tgt, f"assigning to a {type(tgt).__name__}")

    def block(self, body: list[ast.stmt], indent: int) -> list[str]:
        out: list[str] = []
        for stmt in body:
            out.extend(self.stmt(stmt, indent))
        return out

    def stmt(self, node: ast.stmt, indent: int) -> list[str]:
        pad = "    " * indent
        if isinstance(node, ast.Expr):
            if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                return []  # docstring
            raise self.fail(node, "an expression statement")
        if isinstance(node, ast.Pass):
            return []
        if isinstance(node, ast.Assign):
            if len(node.targets) != 1:
                raise self.fail(node, "a chained assignment")
            ctgt, ttype = self.target(node.targets[0])
            return [f"{pad}{ctgt} = {self.assign_value(ttype, node.value)};"]
        if isinstance(node, ast.AugAssign):
            ctgt, ttype = self.target(node.target)
            load = _load_copy(node.target)
            value = ast.BinOp(load, node.op, node.value)
            ast.copy_location(value, node)
            return [f"{pad}{ctgt} = {self.assign_value(ttype, value)};"]
        if isinstance(node, ast.If):
            out = [f"{pad}if ({self.cond(node.test)}) {{"]
            out += self.block(node.body, indent + 1)
            orelse = node.orelse
            while len(orelse) == 1 and isinstance(orelse[0], ast.If):
                out.append(f"{pad}}} else if ({self.cond(orelse[0].test)}) {{")
                out += self.block(orelse[0].body, indent + 1)
                orelse = orelse[0].orelse
            if orelse:
                out.append(f"{pad}}} else {{")
                out += self.block(orelse, indent + 1)
            out.append(f"{pad}}}")
            return out
        if isinstance(node, ast.For):
            return self.for_loop(node, indent)
        if isinstance(node, ast.Break):
            return [f"{pad}break;"]
        if isinstance(node, ast.Continue):
            return [f"{pad}continue;"]
        if isinstance(node, ast.Return):
            if node.value is None or (
                isinstance(node.value, ast.Constant) and node.value.value is None
            ):
                if self.returns is not None:
                    raise self.fail(node, "returning None from a function that returns a value")
                return [f"{pad}return;"]
            if self.returns is None:
                raise self.fail(node, "returning a value from a function declared void")
            return [f"{pad}return {self.assign_value(self.returns, node.value)};"]
        raise self.fail(node, f"the statement {type(node).__name__}")

    def for_loop(self, node: ast.For, indent: int) -> list[str]:
        pad = "    " * indent
        if node.orelse:
            raise self.fail(node, "for ... else")
        if not isinstance(node.target, ast.Name):
            raise self.fail(node, "a loop target that is not a single name")
        it = node.iter
        if not (
            isinstance(it, ast.Call)
            and isinstance(it.func, ast.Name)
            and it.func.id == "range"
            and not it.keywords
            and 1 <= len(it.args) <= 3
        ):
            raise self.fail(node, "a for loop over anything but range(...)")
        args = list(it.args)
        for a in args:
            if self.expr_type(a) != INT:
                raise self.fail(node, "a range() bound that is not an integer")
        start = self.expr(args[0]) if len(args) >= 2 else "0"
        stop = self.expr(args[1] if len(args) >= 2 else args[0])
        step = 1
        if len(args) == 3:
            s = args[2]
            if isinstance(s, ast.UnaryOp) and isinstance(s.op, ast.USub):
                s = s.operand
                sign = -1
            else:
                sign = 1
            if not (isinstance(s, ast.Constant) and isinstance(s.value, int) and s.value):
                raise self.fail(node, "a range() step that is not a non-zero integer literal")
            step = sign * s.value
        self.tmp_count += 1
        k = self.tmp_count
        idx, end = f"tl_i{k}", f"tl_end{k}"
        self.loop_temps += [idx, end]
        cmp = "<" if step > 0 else ">"
        inc = f"{idx} += {step}" if step != 1 else f"++{idx}"
        out = [
            f"{pad}{end} = {stop};",
            f"{pad}for ({idx} = {start}; {idx} {cmp} {end}; {inc}) {{",
            f"{pad}    {self.c_ident(node.target.id, node)} = {idx};",
        ]
        out += self.block(node.body, indent + 1)
        out.append(f"{pad}}}")
        return out

    # ---------------------------------------------------------------- function
    def translate(self) -> TranslatedFunction:
        f = self.fdef
        a = f.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs or a.defaults:
            raise self.fail(f, "varargs, keyword-only, positional-only or default arguments")
        names = [arg.arg for arg in a.args]
        if set(names) != set(self.argspecs):
            raise TranslationError(
                f"{self.qualname}: arguments {names} do not match the specification "
                f"{list(self.argspecs)}"
            )
        for node in ast.walk(f):
            if isinstance(node, ast.FunctionDef | ast.Lambda) and node is not f:
                raise self.fail(node, "a nested function")
            if isinstance(node, ast.Global | ast.Nonlocal):
                raise self.fail(node, "global/nonlocal")
        self.infer_locals()
        self.loop_temps: list[str] = []
        body = self.block(f.body, 1)
        if self.returns is not None and not _always_returns(f.body):
            raise self.fail(f, "a function that may reach its end without returning a value")
        params = []
        for name in names:
            spec = self.argspecs[name]
            cname = self.c_ident(name, f)
            if spec.kind == "array":
                params.append(f"const {self.real} *{cname}")
            elif spec.kind == "array_rw":
                params.append(f"{self.real} *{cname}")
            elif spec.kind == "int":
                params.append(f"int {cname}")
            else:
                params.append(f"{self.real} {cname}")
        used = {
            n.id for n in ast.walk(f) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)
        }
        decls = []
        for name, typ in sorted(self.types.items()):
            ctype = self.real if typ == REAL else "int"
            zero = c_real_literal(0.0, self.float32) if typ == REAL else "0"
            decls.append(f"    {ctype} {self.c_ident(name, f)} = {zero};")
        for t in self.loop_temps:
            decls.append(f"    int {t} = 0;")
        voids = [f"    (void){self.c_ident(n, f)};" for n in names if n not in used]
        voids += [f"    (void){self.c_ident(n, f)};" for n in sorted(self.types) if n not in used]
        rtype = "void" if self.returns is None else (self.real if self.returns == REAL else "int")
        line = f.lineno + self.first_line - 1
        head = [
            f"/* translated from {self.qualname} (line {line} of its source file) */",
            f"static {rtype} {self.c_name}({', '.join(params)})",
            "{",
        ]
        text = "\n".join(head + decls + voids + body + ["}"]) + "\n"
        return TranslatedFunction(self.c_name, text, self.helpers, self.qualname)


class _Unknown(Exception):
    """A local whose type is not known yet (fixed-point iteration)."""


def _load_copy(tgt: ast.AST) -> ast.AST:
    """The load form of an assignment target (for augmented assignment)."""
    if isinstance(tgt, ast.Name):
        return ast.copy_location(ast.Name(tgt.id, ast.Load()), tgt)
    if isinstance(tgt, ast.Subscript):
        return ast.copy_location(ast.Subscript(tgt.value, tgt.slice, ast.Load()), tgt)
    return tgt


def _always_returns(body: list[ast.stmt]) -> bool:
    if not body:
        return False
    last = body[-1]
    if isinstance(last, ast.Return):
        return True
    if isinstance(last, ast.If):
        return _always_returns(last.body) and _always_returns(last.orelse)
    return False


def translate_function(
    func: Callable[..., Any],
    *,
    c_name: str,
    args: Mapping[str, ArgSpec],
    returns: str | None = REAL,
    float32: bool = False,
    real_ctype: str | None = None,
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
    returns : {"real", "int", None}
        Return type (None: ``void``).
    float32 : bool
        Use ``float`` (and the ``f`` math functions and literals) for reals.
    real_ctype : str, optional
        C name of the real type (a typedef of ``double`` or ``float``); default the type.

    Returns
    -------
    TranslatedFunction
        The C text and the helper functions it needs (:func:`helper_definitions`).

    Raises
    ------
    TranslationError
        The function uses something outside the subset (see the module docstring).
    """
    return _Translator(func, c_name, args, float32, returns, real_ctype).translate()
