"""Emit a self-contained C99 module (header + source) for one designed controller.

The controller's behaviour comes from the same definition the simulator runs: the numba
``init``/``step`` kernel of its kind is translated by :mod:`throttlelab.codegen.translate`;
only the parameter vector (as named constants, the calibration struct and the designed
array), the state struct and a thin wrapper (input checks, fault latch, sample counter) are
written here.

The generated module::

    NAME.h   typedef NAME_real_t; NAME_state_t { x[NAME_N_STATES]; k; fault; };
             NAME_cal_t union { p[NAME_N_PARAMS]; struct { v_max; a[4][4]; ... } named; };
             extern const volatile NAME_cal_t NAME_cal;
             NAME_io_t { ref; angle; [current;] voltage; } (for measuring, unused here)
             void NAME_init(NAME_state_t *s, ref, angle[, current]);
             NAME_real_t NAME_step(NAME_state_t *s, ref, angle[, current]);
    NAME.c   the parameter constants, NAME_cal, the translated kernels and the functions

Calibration: ``NAME_cal`` holds the parameter vector (its layout is the vector, no padding;
``NAME_CAL_<CONSTANT>`` names entry k, the constant names of
:mod:`throttlelab.calibration.names`). It is a union of two views of that memory: ``p``,
the vector the code reads, and ``named``, the same entries by the A2L's names (a scalar
``v_max``, a block ``a[rows][cols]`` row-major: the A2L's VAL_BLK, whose SYMBOL_LINK
``NAME_cal.named.a`` gives an address updater the dimensions to check). It sits in the
section :data:`CAL_SECTION` with GCC or Clang on ELF targets (``TL_CAL_SECTION``, empty
elsewhere or as defined by the user). It is not
``static`` (its symbol and DWARF give the A2L's addresses) but has hidden visibility (it is
not exported from a shared library, so an FMU binary exports nothing more). It is
``const volatile``: a plain ``const`` object with an initialiser is folded into the code by
the optimiser, and a patched image or a calibration tool would change nothing. The
translated kernels read it in place (the ``cal`` argument kind of the translator): each use
of an entry is one volatile read of ``NAME_cal.p[k]``, so a change takes effect at the next
call, and nothing is copied per call. The read-only (structural) entries, which size loops
over the state or select a variant, are the designed literals ``NAME_P_<CONSTANT>`` in the
code instead, so a loop bound or a size never comes from calibration memory
(``tests/test_codegen_cal.py`` changes them in a loaded library: no output bit changes).
The arithmetic is that of the kernel on the same numbers, so the results are those of the
designed constants.

``current`` is an argument only where the controller uses it. The caller owns the state
struct; there is no dynamic memory, no recursion and nothing beyond <math.h> and
<stdint.h>. ``NAME_step`` is called once per sample (the dither time is ``t = k h`` with
the sample counter ``k``, as in the simulator); it returns the voltage [V], already limited
to +/- v_max, with the designed anti-windup and dither.

Faults: a NaN angle, an angle outside ``[th_min - margin_low, th_max + margin_high]``, a
non-finite demand or current, or a non-finite output make ``NAME_step`` return 0 V (the
return spring opens the valve) and set a bit in ``s->fault``; the fault is latched (every
later step returns 0 V without touching the state) until ``NAME_init``. The default margins
map the sensor's wire-break window to angles through the nominal potentiometer
characteristic: ``margin_low = (v_open - wire_low) (th_max - th_min) / (v_closed - v_open)``
and ``margin_high = (wire_high - v_closed) (th_max - th_min) / (v_closed - v_open)``
(0.118 rad each for the default throttle), so the C check trips exactly where the
simulator's wire-break detection does.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from ..controllers.base import ControllerDesign
from ..fileio import default_file_mode
from ..params import ThrottleParams
from .translate import (
    ArgSpec,
    TranslationError,
    c_real_literal,
    helper_definitions,
    translate_function,
)

__all__ = [
    "CAL_SECTION",
    "FAULT_BITS",
    "CodegenError",
    "angle_window",
    "generate_c",
    "kernel_module",
    "needs_current",
    "write_c",
]

#: Fault bits of ``state.fault`` (suffix of ``NAME_FAULT_*``) and their meaning.
FAULT_BITS = {
    "ANGLE_NAN": (1, "measured angle is NaN"),
    "ANGLE_RANGE": (2, "measured angle outside [NAME_ANGLE_MIN_RAD, NAME_ANGLE_MAX_RAD]"),
    "DEMAND": (4, "demand is not finite"),
    "CURRENT": (8, "measured current is not finite"),
    "OUTPUT": (16, "the control law produced a non-finite voltage"),
}

#: The ELF section of the calibration struct ``NAME_cal``.
CAL_SECTION = ".tlcal"

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_UNIT = re.compile(r"\s\[([^\]]*)\]")


class CodegenError(ValueError):
    """The controller cannot be generated as C (unknown kind, bad name, translation error)."""


@dataclass(frozen=True)
class _Param:
    macro: str
    value: float
    comment: str
    name: str = ""
    index: int = 0
    unit: str = "-"
    limits: str = ""
    read_only: bool = False


def kernel_module(design: ControllerDesign) -> ModuleType:
    """The kernel module (:data:`throttlelab.controllers.kernels.KERNELS`) of ``design.kind``."""
    from ..controllers.kernels import kernel_for

    try:
        return kernel_for(design.kind)
    except LookupError as exc:
        raise CodegenError(f"controller {design.id!r}: {exc}") from None


def needs_current(design: ControllerDesign) -> bool:
    """Whether the controller's output depends on the measured current (its kernel says)."""
    return bool(kernel_module(design).needs_current(design.params))


def angle_window(
    params: ThrottleParams, margin_rad: float | None = None
) -> tuple[float, float, float, float]:
    """Plausible measured angles: ``(lo, hi, margin_low, margin_high)`` [rad].

    Without ``margin_rad`` the margins are the sensor's wire-break window mapped to angles
    through the nominal potentiometer characteristic (see the module docstring).
    """
    s = params.sensor
    if margin_rad is None:
        rad_per_volt = (params.th_max - params.th_min) / (s.v_closed - s.v_open)
        m_lo = (s.v_open - s.wire_low) * rad_per_volt
        m_hi = (s.wire_high - s.v_closed) * rad_per_volt
    else:
        if not (math.isfinite(margin_rad) and margin_rad >= 0.0):
            raise CodegenError(f"margin_rad: must be a finite number >= 0, got {margin_rad!r}")
        m_lo = m_hi = float(margin_rad)
    return params.th_min - m_lo, params.th_max + m_hi, m_lo, m_hi


def _unit_of(name: str) -> str | None:
    m = _UNIT.search(name)
    return m.group(1) if m else None


def _param_table(design: ControllerDesign, prefix: str) -> list[_Param]:
    """Named constants (macro, value, comment with unit) of the parameter vector."""
    from ..calibration.names import constants

    out: list[_Param] = []
    for c in constants(design):
        text = c.label if _unit_of(c.label) else f"{c.label} [{c.unit}]"
        if c.note:
            text += f": {c.note}"
        limits = "read-only" if c.read_only else f"{c.lower!r} .. {c.upper!r}"
        out.append(
            _Param(
                f"{prefix}_P_{c.name}",
                c.value,
                f"p[{c.index}] {text}",
                c.name,
                c.index,
                c.unit,
                limits,
                c.read_only,
            )
        )
    return out


def _comment(text: str) -> str:
    return text.replace("*/", "* /")


def _named_view(design: ControllerDesign, rt: str) -> list[str]:
    """The members of ``NAME_cal.named``: the calibration's scalars and blocks by name."""
    from ..calibration.names import Block, c_member, constants, layout

    items = layout(constants(design))
    decls = []
    for item in items:
        if isinstance(item, Block):
            dims = "".join(f"[{n}]" for n in item.shape)
            last = item.index + len(item.members) - 1
            decls.append((f"{c_member(item.name)}{dims};", f"p[{item.index}..{last}] {item.name}"))
        else:
            decls.append((f"{c_member(item.name)};", f"p[{item.index}] {item.name}"))
    width = max(len(d) for d, _ in decls)
    return [f"        {rt} {d:<{width}} /* {_comment(c)} */" for d, c in decls]


def _design_target(spec) -> str:
    """What the design was asked for: the settling time, or the explicit closed-loop poles."""
    if spec.poles_rad_s is None:
        return f"a settling time of {spec.settling_time_s:g} s"
    from ..controllers import format_poles

    return f"the closed-loop poles {format_poles(spec.poles_rad_s)} rad/s"


def _kernel_source_hash(mod: ModuleType) -> str:
    text = inspect.getsource(mod.init.py_func) + inspect.getsource(mod.step.py_func)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def generate_c(
    design: ControllerDesign,
    params: ThrottleParams,
    *,
    float32: bool = False,
    name: str | None = None,
    margin_rad: float | None = None,
) -> dict[str, str]:
    """Generate the C99 module of a designed controller.

    Parameters
    ----------
    design : ControllerDesign
        The designed controller (any id of the registry).
    params : ThrottleParams
        The throttle it runs on: the angle range and the sensor window of the fault check.
    float32 : bool, keyword-only
        Single precision (``float`` arithmetic, ``f`` math functions) instead of double.
    name : str, optional, keyword-only
        C prefix and file stem (default ``tl_<id>`` with ``-`` as ``_``).
    margin_rad : float, optional, keyword-only
        Margin of the plausible-angle window beyond ``[th_min, th_max]`` [rad] (default:
        the wire-break window mapped to angles; see :func:`angle_window`).

    Returns
    -------
    dict of str to str
        ``{"NAME.h": header, "NAME.c": source}``.

    Raises
    ------
    CodegenError
        Unknown kernel, invalid name, or a kernel outside the translatable subset.
    """
    name = name if name is not None else "tl_" + re.sub(r"[^A-Za-z0-9]+", "_", design.id)
    if not _IDENT.match(name):
        raise CodegenError(f"name: {name!r} is not a C identifier")
    mod = kernel_module(design)
    prefix = name.upper()
    real = "float" if float32 else "double"
    rt = f"{name}_real_t"
    lit = lambda v: c_real_literal(v, float32)  # noqa: E731
    n_x = max(design.n_states, 1)
    n_p = int(design.params.size)
    cur = needs_current(design)
    lo, hi, m_lo, m_hi = angle_window(params, margin_rad)
    h = float(design.spec.sample_time_s)
    v_max = float(design.params[mod.P_VMAX])
    table = _param_table(design, prefix)

    # the kernels read the calibration in place; the read-only (structural) entries are
    # the designed literals, so loop bounds and sizes never come from calibration memory
    fixed = tuple((p.index, p.macro) for p in table if p.read_only)
    cal = ArgSpec("cal", f"{prefix}_N_PARAMS", source=f"{name}_cal.p", fixed=fixed)
    arrays = {
        "p": cal,
        "x": ArgSpec("array_rw", f"{prefix}_N_STATES"),
    }
    scal = {k: ArgSpec("real") for k in ("ref", "angle", "current")}
    try:
        k_init = translate_function(
            mod.init,
            c_name=f"{name}_kernel_init",
            args={**arrays, **scal},
            returns=None,
            float32=float32,
            real_ctype=rt,
        )
        k_step = translate_function(
            mod.step,
            c_name=f"{name}_kernel_step",
            args={**arrays, **scal, "t": ArgSpec("real")},
            returns="real",
            float32=float32,
            real_ctype=rt,
        )
    except TranslationError as exc:
        raise CodegenError(f"controller {design.id!r}: {exc}") from exc

    states = list(design.state_names) or ["(no state; one unused slot)"]
    cur_arg = f", {rt} current" if cur else ""
    cur_call = ", current" if cur else ""
    src_hash = _kernel_source_hash(mod)
    spec = design.spec
    about = [
        f"Controller {design.id!r} generated by throttlelab codegen; do not edit.",
        f"Designed for {_design_target(spec)} at a sample time of "
        f"{h:g} s; {'float32' if float32 else 'double'} arithmetic.",
        f"Control law translated from {mod.__name__}.init/step (kernel source sha256 {src_hash}).",
    ]

    # ------------------------------------------------------------ calibration
    cal_width = max(len(f"{prefix}_CAL_{p.name}") for p in table)
    cal_header = [
        f"/* Calibration: the parameter vector ({prefix}_N_PARAMS {real}s, no padding), in",
        f" * section {CAL_SECTION} with GCC/Clang on ELF; {name}.a2l (codegen --a2l) describes it.",
        " * The code reads p in place at each use: a change takes effect at the next call;",
        " * read-only entries are compiled in. named is the same memory by the A2L's names",
        " * (a matrix or vector row-major, as its VAL_BLK) for a debugger and SYMBOL_LINKs. */",
        "typedef union {",
        f"    {rt} p[{prefix}_N_PARAMS];",
        "    struct {",
        *_named_view(design, rt),
        "    } named;",
        f"}} {name}_cal_t;",
        "",
        f"extern const volatile {name}_cal_t {name}_cal;",
        "",
        "/* the constants by name: [unit], range */",
    ]
    for p in table:
        macro = f"{prefix}_CAL_{p.name}"
        cal_header.append(
            f"#define {macro:<{cal_width}} ({name}_cal.p[{p.index}]) "
            f"/* [{_comment(p.unit)}] {p.limits} */"
        )
    io_fields = ["ref", "angle", *(["current"] if cur else []), "voltage"]
    cal_header += [
        "",
        "/* The inputs and the output of one sample, for measuring: the A2L's MEASUREMENTs",
        f" * REF, ANGLE{', CURRENT' if cur else ''} and VOLTAGE refer to a variable "
        f"{name}_io_t {name}_io",
        " * that the application defines and fills (the generated code does not use it);",
        f" * X_i, SAMPLES and FAULT to the members of a {name}_state_t {name}_state. */",
        "typedef struct {",
        *[f"    {rt} {f};" for f in io_fields],
        f"}} {name}_io_t;",
        "",
    ]

    # ----------------------------------------------------------------- header
    guard = f"{prefix}_H"
    hd = [
        f"/* {name}.h: {about[0]}",
        *[f" * {a}" for a in about[1:]],
        " *",
        f" * Usage: call {name}_init(&s, ref, angle{cur_call}) at the first sample, then",
        f" * v = {name}_step(&s, ref, angle{cur_call}) once per sample ({h:g} s).",
        f" * ref: {mod.REF_DOC}"
        + "; angle: measured plate angle [rad]"
        + ("; current: measured armature current [A]." if cur else "."),
        " * Returns the armature voltage [V], limited to +/- the calibration's V_MAX",
        f" * (designed: {prefix}_V_MAX_V).",
        " * On a fault it returns 0 V (the spring opens the valve) and sets a bit of",
        " * s.fault (latched until the next init).",
        " */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <stdint.h>",
        "",
        f"typedef {real} {rt};",
        "",
        f"#define {prefix}_N_PARAMS {n_p}",
        f"#define {prefix}_N_STATES {n_x} /* length of the state vector */",
        f"#define {prefix}_NEEDS_CURRENT {int(cur)}",
        f"#define {prefix}_SAMPLE_TIME_S ({lit(h)}) /* [s] call period of {name}_step */",
        f"#define {prefix}_V_MAX_V ({lit(v_max)}) /* [V] output limit */",
        f"#define {prefix}_ANGLE_MIN_RAD ({lit(lo)}) /* [rad] th_min - {m_lo:.6g} rad */",
        f"#define {prefix}_ANGLE_MAX_RAD ({lit(hi)}) /* [rad] th_max + {m_hi:.6g} rad */",
        "",
    ]
    hd.append("/* fault bits of " + f"{name}_state_t.fault */")
    for key, (bit, text) in FAULT_BITS.items():
        if key == "CURRENT" and not cur:
            continue
        hd.append(f"#define {prefix}_FAULT_{key} {bit}u /* {text.replace('NAME', prefix)} */")
    hd += ["", "typedef struct {", f"    {rt} x[{prefix}_N_STATES]; /* controller state:"]
    hd += [f"     * x[{i}] {_comment(s)}" for i, s in enumerate(states)]
    hd += [
        "     */",
        "    uint32_t k;     /* samples since init (dither time t = k h); wraps at 2^32 */",
        "    uint32_t fault; /* latched fault bits (0: none); cleared only by init */",
        f"}} {name}_state_t;",
        "",
        *cal_header,
        f"void {name}_init({name}_state_t *s, {rt} ref, {rt} angle{cur_arg});",
        f"{rt} {name}_step({name}_state_t *s, {rt} ref, {rt} angle{cur_arg});",
        "",
        f"#endif /* {guard} */",
        "",
    ]

    # ----------------------------------------------------------------- source
    width = max(len(p.macro) for p in table)
    sc = [
        f"/* {name}.c: {about[0]}",
        *[f" * {a}" for a in about[1:]],
        " */",
        "#include <math.h>",
        "#include <stdint.h>",
        "",
        f'#include "{name}.h"',
        "",
        "/* Parameter vector of the design, one named constant per entry (SI units). */",
    ]
    for p in table:
        sc.append(f"#define {p.macro:<{width}} ({lit(p.value)}) /* {_comment(p.comment)} */")
    sc += [
        "",
        f"/* The calibration ({name}.h): the designed vector, entry by entry with unit and range.",
        f" * {CAL_SECTION} on GCC/Clang ELF targets; hidden: not exported from a shared library.",
        " * Define TL_CAL_SECTION (e.g. empty, or another section) to override. */",
        "#ifndef TL_CAL_SECTION",
        "#if defined(__GNUC__) && defined(__ELF__)",
        f'#define TL_CAL_SECTION __attribute__((section("{CAL_SECTION}"), visibility("hidden")))',
        "#else",
        "#define TL_CAL_SECTION",
        "#endif",
        "#endif",
        "",
        "/* C99 check that the struct is exactly the vector (no padding) */",
        f"typedef char {name}_cal_layout_check[(sizeof({name}_cal_t) == "
        f"{prefix}_N_PARAMS * sizeof({rt})) ? 1 : -1];",
        "",
        f"TL_CAL_SECTION const volatile {name}_cal_t {name}_cal = {{{{",
    ]
    for p in table:
        ro = ", read-only" if p.read_only else f", {p.limits}"
        sc.append(
            f"    {p.macro + ',':<{width + 1}} /* [{p.index}] {p.name} [{_comment(p.unit)}]{ro} */"
        )
    sc += ["}};", ""]
    ro_names = ", ".join(p.name for p in table if p.read_only) or "none"
    sc += [
        f"/* The kernels read {name}_cal in place, each use of an entry a volatile read (a",
        " * change takes effect at the next call); the read-only (structural) entries",
        f" * ({ro_names}) are the designed {prefix}_P_* literals, so a loop bound or a size",
        " * never comes from calibration memory. */",
    ]
    helpers = helper_definitions(k_init.helpers | k_step.helpers, rt)
    if helpers:
        sc += [helpers, ""]
    sc += [k_init.text, k_step.text]
    zero = lit(0.0)
    checks = [
        f"static uint32_t {name}_check({rt} ref, {rt} angle, {rt} current)",
        "{",
        "    uint32_t f = 0u;",
        f"    if (isnan(angle)) {{\n        f |= {prefix}_FAULT_ANGLE_NAN;",
        f"    }} else if ((angle < {prefix}_ANGLE_MIN_RAD) || (angle > {prefix}_ANGLE_MAX_RAD)) {{",
        f"        f |= {prefix}_FAULT_ANGLE_RANGE;",
        "    }",
        f"    if (!isfinite(ref)) {{\n        f |= {prefix}_FAULT_DEMAND;\n    }}",
    ]
    if cur:
        checks.append(
            f"    if (!isfinite(current)) {{\n        f |= {prefix}_FAULT_CURRENT;\n    }}"
        )
    else:
        checks.append("    (void)current;")
    checks += ["    return f;", "}", ""]
    sc += checks
    cur_val = "current" if cur else zero
    sc += [
        f"void {name}_init({name}_state_t *s, {rt} ref, {rt} angle{cur_arg})",
        "{",
        "    uint32_t j;",
        f"    for (j = 0u; j < {prefix}_N_STATES; ++j) {{",
        f"        s->x[j] = {zero};",
        "    }",
        "    s->k = 0u;",
        f"    s->fault = {name}_check(ref, angle, {cur_val});",
        "    if (s->fault == 0u) {",
        f"        {name}_kernel_init(s->x, ref, angle, {cur_val});",
        "    }",
        "}",
        "",
        f"{rt} {name}_step({name}_state_t *s, {rt} ref, {rt} angle{cur_arg})",
        "{",
        f"    {rt} t;",
        f"    {rt} v;",
        "    if (s->fault == 0u) {",
        f"        s->fault = {name}_check(ref, angle, {cur_val});",
        "    }",
        "    if (s->fault != 0u) {",
        f"        return {zero}; /* safe output */",
        "    }",
        f"    t = ({rt})s->k * {prefix}_SAMPLE_TIME_S;",
        f"    v = {name}_kernel_step(s->x, ref, angle, {cur_val}, t);",
        "    s->k = s->k + 1u;",
        "    if (!isfinite(v)) {",
        f"        s->fault = {prefix}_FAULT_OUTPUT;",
        f"        return {zero};",
        "    }",
        "    return v;",
        "}",
        "",
    ]
    return {f"{name}.h": "\n".join(hd), f"{name}.c": "\n".join(sc)}


def write_c(
    design: ControllerDesign,
    params: ThrottleParams,
    out_dir: str | os.PathLike[str],
    *,
    float32: bool = False,
    name: str | None = None,
    margin_rad: float | None = None,
) -> list[Path]:
    """Generate the C module (:func:`generate_c`) and write it to ``out_dir``.

    Everything is generated before anything is written; the files are written to
    temporary names in ``out_dir`` and renamed into place, so an error leaves no partial
    or truncated output. ``out_dir`` is created if needed.

    Returns
    -------
    list of Path
        The header and the source file.
    """
    files = generate_c(design, params, float32=float32, name=name, margin_rad=margin_rad)
    out = Path(out_dir)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    temps: list[tuple[Path, Path]] = []
    try:
        for fname, text in files.items():
            fd, tmp_name = tempfile.mkstemp(prefix=f".{fname}.", suffix=".tmp", dir=out)
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
            os.chmod(tmp_name, default_file_mode())
            temps.append((Path(tmp_name), out / fname))
        for tmp, final in temps:
            os.replace(tmp, final)
    except BaseException:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return [final for _, final in temps]
