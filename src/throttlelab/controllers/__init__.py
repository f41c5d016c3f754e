"""The controller library: one module per controller, one registry of them all.

Importing the package is cheap: its public names are imported from their modules on first
use (PEP 562), so the metadata of every controller (:data:`CATALOG`, what the listing
commands print) is read without the controller modules, numpy or the compiled kernels;
:data:`REGISTRY`, :func:`design` and :func:`get_controller` (:mod:`.registry`) load them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .catalog import CATALOG, ControllerEntry

if TYPE_CHECKING:  # for type checkers and editors; at run time see __getattr__
    from .base import ControllerDesign, ControllerInfo, DesignError, DesignSpec
    from .poles import accepts_poles, format_pole, format_poles, parse_poles, placed_poles
    from .record import DesignRecord
    from .registry import REGISTRY, design, get_controller

__all__ = [
    "CATALOG",
    "REGISTRY",
    "ControllerDesign",
    "ControllerEntry",
    "ControllerInfo",
    "DesignError",
    "DesignRecord",
    "DesignSpec",
    "accepts_poles",
    "design",
    "format_pole",
    "format_poles",
    "get_controller",
    "parse_poles",
    "placed_poles",
]

#: public name -> the submodule that defines it
_EXPORTS: dict[str, str] = {
    "REGISTRY": "registry", "design": "registry", "get_controller": "registry",
    "ControllerDesign": "base", "ControllerInfo": "base", "DesignError": "base",
    "DesignSpec": "base", "DesignRecord": "record",
    "accepts_poles": "poles", "format_pole": "poles", "format_poles": "poles",
    "parse_poles": "poles", "placed_poles": "poles",
}  # fmt: skip

#: submodules reachable as attributes before anything imported them (as when the package
#: imported every controller module itself)
_SUBMODULES = frozenset({
    "base", "catalog", "common", "dpi", "ipd", "kernels", "lsf", "lti", "obrc", "observer_lsf",
    "open_loop", "p", "pi", "pid", "poles", "polynomial", "record", "registry", "rst", "smc",
})  # fmt: skip


def __getattr__(name: str) -> Any:
    """Import a public name (or a submodule) on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        if name in _SUBMODULES:
            return importlib.import_module(f"{__name__}.{name}")
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the public names not yet imported and the submodules."""
    return sorted(set(globals()) | set(__all__) | _SUBMODULES)
