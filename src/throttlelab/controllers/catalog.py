"""What the registry says about each controller, readable without the controllers themselves.

The listing commands (``throttlelab controllers``) and anything else that only needs the
ids, summaries and flags read this table: it imports nothing but the standard library, so
it costs neither numpy, nor scipy, nor the kernel compiler. The controller modules build
their registry entries from it (:meth:`ControllerInfo.listed
<throttlelab.controllers.base.ControllerInfo.listed>`) and the registry
(:data:`throttlelab.controllers.REGISTRY`) checks on import that it holds exactly these
ids in this order, so the table is the one place the metadata is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

__all__ = ["CATALOG", "ControllerEntry", "closed_loop_ids"]


@dataclass(frozen=True)
class ControllerEntry:
    """The metadata of one controller id, written only here (the registry adds the design).

    Attributes
    ----------
    id : str
        Stable id shared by the API and the CLI.
    summary : str
        One-line description.
    placement : str
        ``"full"``, ``"partial"`` or ``"none"`` (how the closed-loop poles are chosen).
    integral_action : bool
        Whether the structure removes constant errors (zero steady-state error).
    closed_loop : bool
        False for the open-loop voltage source used by experiments.
    default_settling_time_s : float
        Settling time used when none is asked for [s].
    module, attribute : str
        Where the registry entry is: ``throttlelab.controllers.<module>.<attribute>``.
    accepts_poles : bool
        Whether the design takes an explicit set of closed-loop poles
        (``DesignSpec.poles_rad_s``): the pole-placement families (LSF, the observers,
        OBRC, polynomial); not the PID family, the sliding-mode laws or the open loop.
    """

    id: str
    summary: str
    placement: str
    integral_action: bool
    closed_loop: bool = True
    default_settling_time_s: float = 0.1
    module: str = ""
    attribute: str = "INFO"
    accepts_poles: bool = False


_ENTRIES = (
    ControllerEntry(
        "p", "P baseline tuned for critical damping on the reduced model", "partial", False,
        module="p", attribute="INFO",
    ),
    ControllerEntry(
        "p-dither", "P baseline with sinusoidal control dither against static friction",
        "partial", False,
        module="p", attribute="INFO_DITHER",
    ),
    ControllerEntry(
        "pi", "PI baseline, partial pole placement on the reduced model, clamping anti-windup",
        "partial", True, default_settling_time_s=0.4,
        module="pi", attribute="INFO",
    ),
    ControllerEntry(
        "ipd", "IPD (P and filtered D on the angle, I on the error), partial pole placement",
        "partial", True,
        module="ipd", attribute="INFO",
    ),
    ControllerEntry(
        "dpi", "DPI (filtered D on the angle, PI on the error), precompensator, anti-windup",
        "partial", True,
        module="dpi", attribute="INFO",
    ),
    ControllerEntry(
        "dpi-ff",
        "DPI with spring feed-forward (industry practice), precompensator, anti-windup",
        "partial", True,
        module="dpi", attribute="INFO_FF",
    ),
    ControllerEntry(
        "pid", "PID with derivative filter, zero-cancelling precompensator, anti-windup",
        "partial", True,
        module="pid", attribute="INFO",
    ),
    ControllerEntry(
        "lsf", "Linear state feedback (speed by backward difference) with steady-state gain "
        "compensation, all poles at the settling-time pole", "full", False,
        module="lsf", attribute="INFO", accepts_poles=True,
    ),
    ControllerEntry(
        "lsf-i", "LSF + integrator, robust pole placement (pole ratio 20), anti-windup",
        "full", True,
        module="lsf", attribute="INFO_I", accepts_poles=True,
    ),
    ControllerEntry(
        "obs-lsf-i", "Observer-aided LSF + integrator (3rd-order observer from the angle), "
        "robust pole placement, anti-windup", "full", True,
        module="observer_lsf", attribute="INFO", accepts_poles=True,
    ),
    ControllerEntry(
        "obs1-lsf-i", "LSF + integrator aided by Dodds' restructured observer (single "
        "correction loop with filter), robust pole placement, anti-windup", "full", True,
        module="observer_lsf", attribute="INFO_SINGLE_LOOP", accepts_poles=True,
    ),
    ControllerEntry(
        "obrc", "Observer based robust control: LSF on an observer that estimates and "
        "cancels the input-equivalent disturbance", "full", True,
        module="obrc", attribute="INFO", accepts_poles=True,
    ),
    ControllerEntry(
        "poly", "Polynomial (RST, Diophantine) control with integrator, full model, ratio 40",
        "full", True,
        module="polynomial", attribute="INFO", accepts_poles=True,
    ),
    ControllerEntry(
        "poly-2nd",
        "Polynomial (RST, Diophantine) control with integrator, reduced model, ratio 60",
        "full", True,
        module="polynomial", attribute="INFO_2ND", accepts_poles=True,
    ),
    ControllerEntry(
        "poly-2nd-r16",
        "Polynomial (RST) control with integrator, reduced model, ratio 16, Ts 0.2 s",
        "full", True, default_settling_time_s=0.2,
        module="polynomial", attribute="INFO_2ND_R16", accepts_poles=True,
    ),
    ControllerEntry(
        "smc-integrator",
        "sliding-mode control with control-smoothing integrator and variable gain",
        "full", True,
        module="smc", attribute="INFO_INTEGRATOR",
    ),
    ControllerEntry(
        "smc-boundary",
        "boundary-layer sliding-mode control with forward-path integrator, noise filter",
        "full", True,
        module="smc", attribute="INFO_BOUNDARY",
    ),
    ControllerEntry(
        "open-loop",
        "open-loop voltage source: the demand signal is applied as armature voltage [V]",
        "none", False, closed_loop=False,
        module="open_loop", attribute="INFO",
    ),
)  # fmt: skip

#: Every controller id -> its metadata, in the order of the comparison (read-only).
CATALOG: MappingProxyType[str, ControllerEntry] = MappingProxyType({e.id: e for e in _ENTRIES})


def closed_loop_ids() -> tuple[str, ...]:
    """The ids of the closed-loop controllers (those a comparison runs), in catalog order."""
    return tuple(e.id for e in _ENTRIES if e.closed_loop)
