"""The registry of every controller: id -> :class:`~throttlelab.controllers.base.ControllerInfo`.

The registry is a read-only mapping in the order of the catalog
(:mod:`throttlelab.controllers.catalog`, which holds the metadata): a controller's module
is imported when its entry is first read, so designing one controller loads that
controller's design code only (the compiled kernels of all of them load with the
simulator). Iterating over the ids costs nothing; over the entries, it imports them all.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import Any

from ..params import ThrottleParams
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .catalog import CATALOG

__all__ = ["REGISTRY", "design", "get_controller"]


class _Registry(Mapping[str, ControllerInfo]):
    """Controller id -> its registry entry; each module imported on first use."""

    def __init__(self) -> None:
        self._loaded: dict[str, ControllerInfo] = {}

    def __getitem__(self, controller_id: str) -> ControllerInfo:
        info = self._loaded.get(controller_id)
        if info is None:
            entry = CATALOG[controller_id]  # KeyError for an unknown id
            module = importlib.import_module(f"{__package__}.{entry.module}")
            info = getattr(module, entry.attribute)
            if not (isinstance(info, ControllerInfo) and info.id == controller_id):
                raise ImportError(
                    f"controllers: {entry.module}.{entry.attribute} is not the "
                    f"entry of {controller_id!r}"
                )
            self._loaded[controller_id] = info
        return info

    def __iter__(self) -> Iterator[str]:
        return iter(CATALOG)

    def __len__(self) -> int:
        return len(CATALOG)

    def __contains__(self, controller_id: object) -> bool:
        return controller_id in CATALOG

    def __repr__(self) -> str:
        return f"<controller registry: {', '.join(CATALOG)}>"


#: Every controller id -> its registry entry, in the order of the comparison (read-only).
REGISTRY: Mapping[str, ControllerInfo] = _Registry()


def get_controller(controller_id: str) -> ControllerInfo:
    """The registry entry of ``controller_id``; ``KeyError`` lists the known ids."""
    try:
        return REGISTRY[controller_id]
    except KeyError:
        raise KeyError(
            f"controller: unknown id {controller_id!r}; known: {', '.join(REGISTRY)}"
        ) from None


def design(controller_id: str, params: ThrottleParams, **spec: Any) -> ControllerDesign:
    """Design controller ``controller_id`` for ``params``; keywords go to :class:`DesignSpec`."""
    return get_controller(controller_id).design(params, DesignSpec(**spec))
