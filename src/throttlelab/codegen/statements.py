"""The statement half of the kernel translator: statements, loops and the C function.

:class:`FunctionTranslator` extends :class:`~.expressions.ExpressionTranslator` with
assignments (to locals and writable array entries), ``if``/``elif``/``else``, ``for`` over
``range`` (bounds evaluated once, the index keeping Python's value after the loop),
``break``/``continue``/``pass``/``return``, and the function around them: every local
declared at its top, initialised to zero.
"""

from __future__ import annotations

import ast

from .cbase import INT, REAL, TranslatedFunction, TranslationError, c_real_literal
from .expressions import ExpressionTranslator

__all__ = ["FunctionTranslator"]


class FunctionTranslator(ExpressionTranslator):
    """Translate one kernel function into a static C99 function (:meth:`translate`)."""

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
                if kind in ("array", "array_rw", "cal"):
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
    def extra_params(self) -> list[str]:
        """C parameters after the Python ones (none here; tuple results add out pointers)."""
        return []

    def c_return_type(self) -> str:
        """The C return type of the function."""
        if self.returns is None:
            return "void"
        return self.real if self.returns == REAL else "int"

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
            if spec.kind == "cal":
                continue  # a global, read in place
            if spec.kind == "array":
                params.append(f"const {self.real} *{cname}")
            elif spec.kind == "array_rw":
                params.append(f"{self.real} *{cname}")
            elif spec.kind == "int":
                params.append(f"int {cname}")
            else:
                params.append(f"{self.real} {cname}")
        params += self.extra_params()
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
        voids = [
            f"    (void){self.c_ident(n, f)};"
            for n in names
            if n not in used and self.argspecs[n].kind != "cal"
        ]
        voids += [f"    (void){self.c_ident(n, f)};" for n in sorted(self.types) if n not in used]
        rtype = self.c_return_type()
        line = f.lineno + self.first_line - 1
        head = [
            f"/* translated from {self.qualname} (line {line} of its source file) */",
            f"static {rtype} {self.c_name}({', '.join(params)})",
            "{",
        ]
        text = "\n".join(head + decls + voids + body + ["}"]) + "\n"
        return TranslatedFunction(self.c_name, text, self.helpers, self.qualname)


def _load_copy(tgt: ast.expr) -> ast.expr:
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
