"""The registry of every controller: id -> :class:`~throttlelab.controllers.base.ControllerInfo`.

Importing it imports every controller module (and with them the compiled kernels); the
metadata alone is in :mod:`throttlelab.controllers.catalog`, which the registry matches
id for id.
"""

from __future__ import annotations

from ..params import ThrottleParams
from . import dpi, ipd, lsf, obrc, observer_lsf, open_loop, p, pi, pid, polynomial, smc
from .base import ControllerDesign, ControllerInfo, DesignSpec
from .catalog import CATALOG

__all__ = ["REGISTRY", "design", "get_controller"]

#: Every controller id -> its registry entry, in the order of the comparison.
REGISTRY: dict[str, ControllerInfo] = {
    info.id: info
    for info in (
        p.INFO,
        p.INFO_DITHER,
        pi.INFO,
        ipd.INFO,
        dpi.INFO,
        dpi.INFO_FF,
        pid.INFO,
        lsf.INFO,
        lsf.INFO_I,
        observer_lsf.INFO,
        observer_lsf.INFO_SINGLE_LOOP,
        obrc.INFO,
        polynomial.INFO,
        polynomial.INFO_2ND,
        polynomial.INFO_2ND_R16,
        smc.INFO_INTEGRATOR,
        smc.INFO_BOUNDARY,
        open_loop.INFO,
    )  # fmt: skip
}
if tuple(REGISTRY) != tuple(CATALOG):  # the listings read the catalog: keep them one
    raise ImportError(
        f"controllers: the registry {tuple(REGISTRY)} differs from the catalog {tuple(CATALOG)}"
    )


def get_controller(controller_id: str) -> ControllerInfo:
    """The registry entry of ``controller_id``; ``KeyError`` lists the known ids."""
    try:
        return REGISTRY[controller_id]
    except KeyError:
        raise KeyError(
            f"controller: unknown id {controller_id!r}; known: {', '.join(REGISTRY)}"
        ) from None


def design(controller_id: str, params: ThrottleParams, **spec: object) -> ControllerDesign:
    """Design controller ``controller_id`` for ``params``; keywords go to :class:`DesignSpec`."""
    return get_controller(controller_id).design(params, DesignSpec(**spec))
