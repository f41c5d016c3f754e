"""The compiled (numba) controller kernels: THE list of them, and the dispatch made from it.

A kernel module holds only what runs per sample, in plain scalar arithmetic so that the
same definition is compiled by numba, inlined into the simulator and translated to C
(:mod:`throttlelab.codegen`). ``init`` and ``step`` are numba functions with
``inline="always"``: inlined in numba's IR, so the batch kernel's loop holds the
controller's arithmetic itself; called as separately compiled functions they cost the batch
kernel about a third of its speed (BENCHMARKS.md, "Round four"). Every module of
:data:`KERNELS` exposes:

``KIND``
    Its unique dispatch code (``ControllerDesign.kind``).
``init(p, x, ref, angle, current)``, ``step(p, x, ref, angle, current, t) -> volts``
    The numba kernels (``p`` parameter vector, ``x`` state vector, updated in place).
``P_VMAX`` and the other ``P_*`` / ``X_*`` constants
    Named indices of the parameter and state vectors (plain module-level integers, so the
    C translator inlines them); the design side packs and unpacks with the same names.
``needs_current(p) -> bool``
    Whether the output depends on the measured current (the C interface omits it if not).
``REF_DOC``, ``PARAM_NOTES``, ``param_unit_ratios(p, state_units)``
    What code generation writes into the C comments: the meaning of the demand input,
    notes on parameters, and the units of parameters whose names carry none.

Adding a kernel: one new module here and one entry of :data:`KERNELS`. The dispatcher
(``controller_init``, ``controller_step``, ``controller_step_batch``: an ``if``/``elif`` over
the kinds, since numba cannot loop over a Python list in compiled code) is generated from
the list by :mod:`._generate` into the kernel cache folder, so numba caches it like any
other compiled module.
"""

from __future__ import annotations

from types import ModuleType

from . import lti, open_loop, smc
from ._generate import load_dispatcher

__all__ = [
    "FALLBACK",
    "KERNELS",
    "REQUIRED",
    "controller_init",
    "controller_step",
    "controller_step_batch",
    "kernel_for",
]

#: Every compiled controller kernel; the dispatcher tests the kinds in this order.
KERNELS: tuple[ModuleType, ...] = (lti, smc, open_loop)
#: The kernel that also serves an unknown kind code (the voltage source).
FALLBACK: ModuleType = open_loop
#: Names every kernel module must define.
REQUIRED = (
    "KIND",
    "init",
    "step",
    "P_VMAX",
    "needs_current",
    "REF_DOC",
    "PARAM_NOTES",
    "param_unit_ratios",
)


def _index(kernels: tuple[ModuleType, ...]) -> dict[int, ModuleType]:
    """Kind code -> kernel module; checks the required names and that the kinds differ."""
    by_kind: dict[int, ModuleType] = {}
    for mod in kernels:
        missing = [name for name in REQUIRED if not hasattr(mod, name)]
        if missing:
            raise ImportError(f"kernel {mod.__name__} lacks {', '.join(missing)}")
        if mod.KIND in by_kind:
            raise ImportError(
                f"kernels {by_kind[mod.KIND].__name__} and {mod.__name__} share KIND {mod.KIND}"
            )
        by_kind[mod.KIND] = mod
    return by_kind


_BY_KIND = _index(KERNELS)


def kernel_for(kind: int) -> ModuleType:
    """The kernel module of dispatch code ``kind``; ``LookupError`` names the known kinds."""
    try:
        return _BY_KIND[int(kind)]
    except KeyError:
        known = ", ".join(f"{k} ({m.__name__.rpartition('.')[2]})" for k, m in _BY_KIND.items())
        raise LookupError(f"no controller kernel of kind {kind}; known: {known}") from None


_dispatch = load_dispatcher(KERNELS, FALLBACK)
controller_init = _dispatch.controller_init
controller_step = _dispatch.controller_step
controller_step_batch = _dispatch.controller_step_batch
