"""The expression half of the kernel translator: source, names, type inference, expressions.

:class:`ExpressionTranslator` parses one kernel function, infers the C type of each local
(``int``, ``bool`` or real, to a fixed point), and writes C for expressions: arithmetic with
Python's semantics (true division, floor ``//`` and ``%``), comparisons, boolean operators,
conditionals, array reads, the allowed calls, and module-level ``int``/``float`` constants
of the kernel's module (the kernels' named indices) inlined as literals.
"""

from __future__ import annotations

import ast
import inspect
import keyword
import math
import textwrap
from collections.abc import Callable, Mapping
from typing import Any

from .cbase import (
    BINOPS,
    BOOL,
    C_RESERVED,
    CMPOPS,
    INT,
    MATH_CONSTS,
    MATH_FUNCS,
    REAL,
    ArgSpec,
    TranslationError,
    c_real_literal,
    join_types,
)

__all__ = ["ExpressionTranslator"]


class _Unknown(Exception):
    """A local whose type is not known yet (fixed-point iteration)."""


class ExpressionTranslator:
    """Reads one kernel's source; infers the types of its locals; translates expressions.

    :class:`~.statements.FunctionTranslator` adds the statements and the function around.
    """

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
        return name + "_" if name in C_RESERVED or keyword.iskeyword(name) else name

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
                aug = ast.copy_location(ast.BinOp(node.target, node.op, node.value), node)
                assigned.append((node.target.id, aug, node))
            elif isinstance(node, ast.For) and isinstance(node.target, ast.Name):
                assigned.append((node.target.id, None, node))
        for name, _, node in assigned:
            if name in self.argspecs:
                spec = self.argspecs[name]
                if spec.kind in ("array", "array_rw", "cal"):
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
                    new = typ if old is None else join_types(old, typ)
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
            if self.is_math(node.value) and node.attr in MATH_CONSTS:
                return REAL
            raise self.fail(node, f"the attribute {node.attr!r}")
        if isinstance(node, ast.BinOp):
            op = BINOPS.get(type(node.op))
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
            for cmp in node.ops:
                if type(cmp) not in CMPOPS:
                    raise self.fail(node, f"the comparison {type(cmp).__name__}")
            for v in [node.left, *node.comparators]:
                if et(v) == BOOL:
                    raise self.fail(node, "a comparison of bools")
            return BOOL
        if isinstance(node, ast.IfExp):
            et(node.test)
            try:
                return join_types(et(node.body), et(node.orelse))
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
            if fn.attr not in MATH_FUNCS:
                raise self.fail(node, f"math.{fn.attr}")
            nargs, rtype, _ = MATH_FUNCS[fn.attr]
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

    def _array_arg(self, node: ast.Subscript) -> str:
        """The name of the array argument that ``node`` indexes (anything else: refused)."""
        v = node.value
        if not (
            isinstance(v, ast.Name)
            and v.id in self.argspecs
            and self.argspecs[v.id].kind in ("array", "array_rw", "cal")
        ):
            raise self.fail(node, "indexing anything but an array argument")
        return v.id

    def _refuse_negative(self, node: ast.Subscript, index: ast.AST) -> None:
        """Refuse a literal negative index (Python's from-the-end meaning has no C twin)."""
        if isinstance(index, ast.UnaryOp) and isinstance(index.op, ast.USub):
            raise self.fail(node, "a negative index")
        if isinstance(index, ast.Constant) and isinstance(index.value, int) and index.value < 0:
            raise self.fail(node, "a negative index")

    def _array_name(self, node: ast.Subscript) -> str:
        name = self._array_arg(node)
        if isinstance(node.slice, ast.Slice | ast.Tuple):
            raise self.fail(node, "a slice or multi-dimensional index")
        self._refuse_negative(node, node.slice)
        return name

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
            if isinstance(node.value, float):
                return c_real_literal(node.value, self.float32)
            raise self.fail(node, f"the constant {node.value!r}")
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
            if self.argspecs[name].kind == "cal":
                return self.cal_read(name, node)
            return f"{self.c_ident(name, node)}[{self.expr(node.slice)}]"
        if isinstance(node, ast.Attribute):
            self.expr_type(node)
            return c_real_literal(MATH_CONSTS[node.attr], self.float32)
        if isinstance(node, ast.BinOp):
            typ = self.expr_type(node)
            op = BINOPS[type(node.op)]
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
            lhs = node.left
            for cmp, rhs in zip(node.ops, node.comparators, strict=True):
                parts.append(f"({self.expr(lhs)} {CMPOPS[type(cmp)]} {self.expr(rhs)})")
                lhs = rhs
            return parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")"
        if isinstance(node, ast.IfExp):
            typ = self.expr_type(node)
            conv = self.as_real if typ == REAL else self.expr
            return f"({self.expr(node.test)} ? {conv(node.body)} : {conv(node.orelse)})"
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(node, f"the expression {type(node).__name__}")

    def const_index(self, node: ast.AST) -> int | None:
        """The value of an integer constant index (literal, module constant, + - * of
        those), or None if it depends on a local or an argument."""
        if isinstance(node, ast.Constant):
            v = node.value
            return v if isinstance(v, int) and not isinstance(v, bool) else None
        if isinstance(node, ast.Name):
            if node.id in self.argspecs or node.id in self.types:
                return None
            v = self.globals.get(node.id)
            return v if isinstance(v, int) and not isinstance(v, bool) else None
        if isinstance(node, ast.BinOp) and type(node.op) in (ast.Add, ast.Sub, ast.Mult):
            a, b = self.const_index(node.left), self.const_index(node.right)
            if a is None or b is None:
                return None
            return {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}[type(node.op)]
        return None

    def cal_read(self, name: str, node: ast.Subscript) -> str:
        """A read of the ``cal`` array ``name``: its fixed constant, or a read of its
        source in place."""
        spec = self.argspecs[name]
        k = self.const_index(node.slice)
        fixed = dict(spec.fixed)
        if k is not None and k < 0:
            raise self.fail(node, "a negative index")
        if k is not None and k in fixed:
            return fixed[k]
        if spec.source is None:
            raise self.fail(node, f"the array {name!r} without a C source")
        index = self.int_literal(k, node) if k is not None else self.expr(node.slice)
        return f"{spec.source}[{index}]"

    def math_name(self, name: str) -> str:
        base = MATH_FUNCS[name][2]
        if self.float32 and not base.startswith("is"):
            return base + "f"
        return base

    def call(self, node: ast.Call) -> str:
        typ = self.expr_type(node)
        fn = node.func
        if isinstance(fn, ast.Attribute):
            args = ", ".join(self.as_real(a) for a in node.args)
            text = f"{self.math_name(fn.attr)}({args})"
            return f"({text} != 0)" if MATH_FUNCS[fn.attr][1] == BOOL else text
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
