"""Translator extensions for kernels built from several functions (the plant kernel).

:class:`KernelTranslator` adds three constructs to the subset of
:class:`~.statements.FunctionTranslator`, each only where the caller of
:func:`~.translate.translate_function` declares it (a controller kernel translates exactly
as before):

* **2-D arrays**: an array argument declared with ``ArgSpec(..., cols=C)`` may be indexed
  ``a[row, col]`` (both integers); in C it is the row-major ``a[row * C + col]``;
* **calls of other translated functions**: ``callees`` maps a Python function (the numba
  dispatcher, found by identity among the kernel module's globals) to its :class:`Callee`
  (C name, argument kinds, result). Array arguments are passed through by name, scalars
  converted as the callee declares them; a call may be a value (scalar result), a statement
  (no result) or the right side of a tuple assignment;
* **tuple results**: ``returns=("real", "real", "bool")`` makes a ``void`` C function with one
  out pointer per element (``real *tl_r0, ..., int *tl_r2``); ``return a, b, c`` writes them,
  ``return g(...)`` of a callee with the same result types forwards them, and
  ``a, b, c = g(...)`` passes ``&a, &b, &c``.

Python evaluates a whole tuple before binding it; the C writes the out pointers one after
the other, which is the same because a callee reads only its own (by-value) scalars.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .cbase import BOOL, INT, REAL, ArgSpec
from .statements import FunctionTranslator

__all__ = ["Callee", "KernelTranslator", "Returns"]

#: What a translated function gives back: one type, a tuple of types, or nothing.
Returns = str | tuple[str, ...] | None


@dataclass(frozen=True)
class Callee:
    """A function translated earlier that the function being translated may call.

    Attributes
    ----------
    c_name : str
        Its C name.
    args : tuple of ArgSpec
        Its arguments in order (scalars ``real``/``int``, arrays ``array``/``array_rw``).
    returns : str, tuple of str or None
        Its result type(s) (``real``, ``int``, ``bool``), as given to the translator.
    """

    c_name: str
    args: tuple[ArgSpec, ...]
    returns: Returns


class KernelTranslator(FunctionTranslator):
    """:class:`FunctionTranslator` plus 2-D arrays, calls and tuple results (module doc)."""

    callees: Mapping[Any, Callee] = {}

    # ---------------------------------------------------------------- helpers
    def _callee(self, node: ast.AST) -> Callee | None:
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
            return None
        name = node.func.id
        if name in self.types or name in self.argspecs:
            return None
        obj = self.globals.get(name)
        for fn, spec in self.callees.items():
            if obj is fn:
                return spec
        return None

    def _tuple_returns(self) -> bool:
        return isinstance(self.returns, tuple)

    def _index2(self, node: ast.Subscript, provisional: set[str] | None) -> tuple[str, ast.AST]:
        name = self._array_name_2d(node)
        sl = node.slice
        assert isinstance(sl, ast.Tuple)
        for ix in sl.elts:
            if self.expr_type(ix, provisional) != INT:
                raise self.fail(node, "a non-integer index")
        return name, sl

    def _array_name_2d(self, node: ast.Subscript) -> str:
        name = self._array_arg(node)
        sl = node.slice
        if self.argspecs[name].cols is None or not (
            isinstance(sl, ast.Tuple) and len(sl.elts) == 2
        ):
            raise self.fail(node, "a slice or multi-dimensional index")
        for ix in sl.elts:
            self._refuse_negative(node, ix)
        return name

    def _flat(self, node: ast.Subscript) -> str:
        name, sl = self._index2(node, None)
        row, col = (self.expr(e) for e in sl.elts)  # type: ignore[attr-defined]
        cols = self.argspecs[name].cols
        return f"{self.c_ident(name, node)}[(({row}) * ({cols})) + ({col})]"

    def _call_args(self, node: ast.Call, spec: Callee) -> list[str]:
        if node.keywords or len(node.args) != len(spec.args):
            raise self.fail(node, f"a call of {spec.c_name} with other arguments than declared")
        out = []
        for arg, want in zip(node.args, spec.args, strict=True):
            if want.kind in ("array", "array_rw"):
                ok = isinstance(arg, ast.Name) and arg.id in self.argspecs
                have = self.argspecs[arg.id] if ok else None  # type: ignore[attr-defined]
                if have is None or have.kind not in ("array", "array_rw"):
                    raise self.fail(node, "passing anything but an array argument as an array")
                if want.kind == "array_rw" and have.kind != "array_rw":
                    raise self.fail(node, "passing a read-only array to a writing function")
                if want.cols != have.cols:
                    raise self.fail(node, "passing an array of another shape")
                out.append(self.c_ident(arg.id, arg))  # type: ignore[attr-defined]
                continue
            t = self.expr_type(arg)
            if want.kind == INT:
                if t == REAL:
                    raise self.fail(node, "passing a real as an integer argument")
                out.append(self.expr(arg))
            else:
                if t == BOOL:
                    raise self.fail(node, "a bool argument")
                out.append(self.as_real(arg))
        return out

    # ---------------------------------------------------------------- expressions
    def expr_type(self, node: ast.AST, provisional: set[str] | None = None) -> str:
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Tuple):
            self._index2(node, provisional)
            return REAL
        return super().expr_type(node, provisional)

    def call_type(self, node: ast.Call, et: Any) -> str:
        spec = self._callee(node)
        if spec is None:
            return super().call_type(node, et)
        if spec.returns is None or isinstance(spec.returns, tuple):
            raise self.fail(node, f"the result of {spec.c_name} (a tuple or none) used as a value")
        for arg, want in zip(node.args, spec.args, strict=False):
            if want.kind not in ("array", "array_rw"):
                et(arg)
        return spec.returns

    def expr(self, node: ast.AST) -> str:
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Tuple):
            return self._flat(node)
        return super().expr(node)

    def call(self, node: ast.Call) -> str:
        spec = self._callee(node)
        if spec is None:
            return super().call(node)
        self.expr_type(node)
        return f"{spec.c_name}({', '.join(self._call_args(node, spec))})"

    # ---------------------------------------------------------------- statements
    def target(self, tgt: ast.AST) -> tuple[str, str]:
        if isinstance(tgt, ast.Subscript) and isinstance(tgt.slice, ast.Tuple):
            name = self._array_name_2d(tgt)
            if self.argspecs[name].kind != "array_rw":
                raise self.fail(tgt, f"writing to the read-only array {name!r}")
            return self._flat(tgt), REAL
        return super().target(tgt)

    def infer_locals(self) -> None:
        for node in ast.walk(self.fdef):
            if not (isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Tuple)):
                continue
            spec = self._callee(node.value)
            tgt = node.targets[0]
            if spec is None or not isinstance(spec.returns, tuple):
                raise self.fail(node, "a Tuple assignment from anything but a tuple-returning call")
            if len(spec.returns) != len(tgt.elts):
                raise self.fail(node, f"unpacking {len(spec.returns)} results into {len(tgt.elts)}")
            names = [e.id for e in tgt.elts if isinstance(e, ast.Name)]
            if len(names) != len(tgt.elts) or len(set(names)) != len(names):
                raise self.fail(node, "a Tuple target that is not distinct names")
            for name, typ in zip(names, spec.returns, strict=True):
                if name in self.argspecs:
                    if self.arg_type(name) not in (typ, INT if typ == BOOL else typ):
                        raise self.fail(node, f"assigning a {typ} to the argument {name!r}")
                    continue
                old = self.types.get(name)
                if old is not None and old != typ:
                    raise self.fail(node, f"{name!r} bound to a {typ} and a {old}")
                self.types[name] = typ
        super().infer_locals()

    def stmt(self, node: ast.stmt, indent: int) -> list[str]:
        pad = "    " * indent
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Tuple):
            spec = self._callee(node.value)
            assert spec is not None and isinstance(spec.returns, tuple)  # infer_locals checked
            outs = []
            for elt, typ in zip(node.targets[0].elts, spec.returns, strict=True):
                ctgt, ttype = self.target(elt)
                if (ttype == REAL) != (typ == REAL):
                    raise self.fail(node, f"unpacking a {typ} into the {ttype} {ctgt!r}")
                outs.append(f"&{ctgt}")
            args = self._call_args(node.value, spec)  # type: ignore[arg-type]
            return [f"{pad}{spec.c_name}({', '.join(args + outs)});"]
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
            spec = self._callee(node.value)
            if spec is not None:
                if spec.returns is not None:
                    raise self.fail(node, f"discarding the result of {spec.c_name}")
                return [f"{pad}{spec.c_name}({', '.join(self._call_args(node.value, spec))});"]
        if isinstance(node, ast.Return) and self._tuple_returns():
            return self._tuple_return(node, pad)
        return super().stmt(node, indent)

    def _tuple_return(self, node: ast.Return, pad: str) -> list[str]:
        types = self.returns
        assert isinstance(types, tuple)
        value = node.value
        spec = self._callee(value) if value is not None else None
        if spec is not None:
            if spec.returns != types:
                raise self.fail(node, f"returning the results of {spec.c_name} of other types")
            outs = [f"tl_r{k}" for k in range(len(types))]
            args = self._call_args(value, spec)
            return [f"{pad}{spec.c_name}({', '.join(args + outs)});", f"{pad}return;"]
        if not (isinstance(value, ast.Tuple) and len(value.elts) == len(types)):
            raise self.fail(node, f"a return that is not a tuple of {len(types)} values")
        out = []
        for k, (elt, typ) in enumerate(zip(value.elts, types, strict=True)):
            if typ == BOOL and self.expr_type(elt) != BOOL:
                raise self.fail(node, f"returning a number as the bool result {k}")
            if typ != BOOL and self.expr_type(elt) == BOOL:
                raise self.fail(node, f"returning a bool as the {typ} result {k}")
            out.append(f"{pad}*tl_r{k} = {self.assign_value(typ, elt)};")
        return [*out, f"{pad}return;"]

    # ---------------------------------------------------------------- function
    def extra_params(self) -> list[str]:
        if not self._tuple_returns():
            return []
        types = self.returns
        assert isinstance(types, tuple)
        return [f"{self.real if t == REAL else 'int'} *tl_r{k}" for k, t in enumerate(types)]

    def c_return_type(self) -> str:
        return "void" if self._tuple_returns() else super().c_return_type()
