"""The fixed C of the FMUs: files under ``codegen/c/``, read as package data and filled in.

The C that does not depend on the model (the FMI state machine, the get/set functions, the
FMU state functions, the plant's step and sensor glue, ...) lives in real ``.c``/``.h``
files beside this module, read through :mod:`importlib.resources` (so they ship in the
wheel as package data); Python generates only the tables and constants (value
references, start values, ranges, names, dependency tables, the translated kernels).

A template is C with three additions, all processed here and never seen by a compiler:

``//@ text``
    A line starting with ``//@`` and a space is a comment about the template; it is
    dropped.
``//@if NAME`` ... ``//@else`` ... ``//@end``
    Lines kept only when the field ``NAME`` is true (else the ``//@else`` part). Blocks
    nest. :func:`fmi_fields` sets ``fmi2``/``fmi3`` so that one file serves both FMI
    versions, with only what differs between them inside such blocks.
``@NAME@``
    Replaced by the field ``NAME`` (``str()`` of it); the text put in is not scanned
    again. A placeholder without a field is an error naming the template and the field.

:func:`fmi_fields` gives the words that differ between FMI 2.0 and 3.0 where the code is
otherwise the same: ``@fmi@`` (``fmi2``/``fmi3``, the prefix of every FMI name, so
``@fmi@Status``, ``@fmi@Error``, ``@fmi@OK``, ``@fmi@DoStep``), ``@FMI@`` (``FMI 2.0``/
``FMI 3.0``, in messages), ``@Instance@`` (``fmi2Component``/``fmi3Instance``) and
``@Real@`` (``fmi2Real``/``fmi3Float64``), ``@version@`` (``2``/``3``), ``@FMUState@``
(``FMUstate``/``FMUState``, as in ``@fmi@GetFMUState``), ``@Deserialize@``
(``DeSerialize``/``Deserialize``), ``@token@`` (``GUID``/``instantiation token``) and
``@alloc@`` (the instance's allocator: the importer's ``m->alloc_memory``/``calloc``).
"""

from __future__ import annotations

import re
from functools import cache
from importlib import resources

__all__ = ["TemplateError", "c_template", "fmi_fields", "render", "template_names"]

_PLACEHOLDER = re.compile(r"@([A-Za-z_][A-Za-z0-9_]*)@")
_DIRECTIVE = re.compile(r"//@(if\s+([A-Za-z_][A-Za-z0-9_]*)|else|end)\s*\Z")


class TemplateError(ValueError):
    """A template of ``codegen/c`` is missing, malformed or lacks a field."""


@cache
def c_template(name: str) -> str:
    """The text of the template ``codegen/c/NAME`` (cached; package data).

    Raises
    ------
    TemplateError
        No such file in the installed package.
    """
    path = resources.files(__package__).joinpath("c", name)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TemplateError(f"codegen/c/{name}: no such template in the package") from None


def template_names() -> list[str]:
    """The file names of every template under ``codegen/c`` (sorted)."""
    folder = resources.files(__package__).joinpath("c")
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".c", ".h")))


def _select(name: str, text: str, fields: dict[str, object]) -> str:
    """The lines of ``text`` that its ``//@if`` blocks keep; template comments dropped."""
    keep: list[str] = []
    stack: list[tuple[bool, bool]] = []  # (this block's condition, the enclosing state)
    on = True
    for number, line in enumerate(text.splitlines(keepends=True), 1):
        stripped = line.strip()
        if stripped.startswith("//@ ") or stripped == "//@":
            continue
        match = _DIRECTIVE.match(stripped)
        if match is None:
            if on:
                keep.append(line)
            continue
        if match.group(2) is not None:
            if match.group(2) not in fields:
                raise TemplateError(
                    f"codegen/c/{name}:{number}: //@if {match.group(2)}: no such field"
                )
            cond = bool(fields[match.group(2)])
            stack.append((cond, on))
            on = on and cond
        elif not stack:
            raise TemplateError(f"codegen/c/{name}:{number}: //@{match.group(1)} without //@if")
        elif match.group(1) == "else":
            cond, outer = stack[-1]
            on = outer and not cond
        else:
            on = stack.pop()[1]
    if stack:
        raise TemplateError(f"codegen/c/{name}: //@if without //@end")
    return "".join(keep)


def render(name: str, /, **fields: object) -> str:
    """The C of template ``name`` with its blocks chosen and placeholders filled.

    Parameters
    ----------
    name : str
        File name under ``codegen/c`` (``fmi_runtime.c``).
    **fields
        The values of the ``@NAME@`` placeholders and the conditions of ``//@if NAME``.

    Raises
    ------
    TemplateError
        A placeholder or condition without a field, or unbalanced ``//@if``/``//@end``.
    """
    text = _select(name, c_template(name), fields)

    def fill(match: re.Match[str]) -> str:
        key = match.group(1)
        if key not in fields:
            raise TemplateError(f"codegen/c/{name}: @{key}@: no such field")
        return str(fields[key])

    return _PLACEHOLDER.sub(fill, text)


def fmi_fields(fmi: int) -> dict[str, object]:
    """The fields that make a shared template FMI 2.0 (``fmi=2``) or FMI 3.0 C."""
    if fmi not in (2, 3):
        raise ValueError(f"fmi: must be 2 or 3, got {fmi!r}")
    return {
        "fmi2": fmi == 2,
        "fmi3": fmi == 3,
        "fmi": f"fmi{fmi}",
        "FMI": f"FMI {fmi}.0",
        "Instance": "fmi2Component" if fmi == 2 else "fmi3Instance",
        "Real": "fmi2Real" if fmi == 2 else "fmi3Float64",
        "version": str(fmi),
        "FMUState": "FMUstate" if fmi == 2 else "FMUState",
        "Deserialize": "DeSerialize" if fmi == 2 else "Deserialize",
        "token": "GUID" if fmi == 2 else "instantiation token",
        "alloc": "m->alloc_memory" if fmi == 2 else "calloc",
    }
