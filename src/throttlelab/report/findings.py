"""Findings in words, computed from the comparison's rows (no plotting, no simulation).

Every function here is a pure function of the rows of a
:class:`~throttlelab.report.Comparison` (dicts keyed by :data:`throttlelab.report.COLUMNS`),
so a synthetic table with a known answer tests it. Speed is the achieved settling time on
the nonlinear plant (``nl_settling_s``, the 5 % band of the design step); robustness is the
tolerated Monte Carlo parameter spread ``tolerated_sigma``. Each :class:`Finding` names the
rows it is based on, so the report can link to them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "FAMILIES",
    "Finding",
    "LimitCycle",
    "MarginShortfall",
    "below_margin_guides",
    "family_of",
    "fastest_tolerant",
    "findings",
    "limit_cycles",
    "most_robust_near_fastest",
    "non_dominated",
]

Row = Mapping[str, Any]

#: controller families of the overview, in display order: family -> controller modules
FAMILIES: dict[str, tuple[str, ...]] = {
    "PID family": ("p", "pi", "ipd", "dpi", "pid"),
    "state feedback": ("lsf", "observer_lsf", "obrc"),
    "polynomial": ("polynomial", "rst"),
    "sliding mode": ("smc",),
}
#: guide lines of the margins: upper gain margin [dB], phase margin [deg]
GAIN_GUIDE_DB = 6.0
PHASE_GUIDE_DEG = 45.0
#: limit-cycle amplitude above which a design is said to limit-cycle [mrad]
LIMIT_CYCLE_MRAD = 1.0


def family_of(controller_id: str) -> str:
    """The family of a registered controller (by the module that designs it), or ``other``."""
    from ..controllers import REGISTRY

    info = REGISTRY.get(controller_id)
    module = info.design.__module__.rsplit(".", 1)[-1] if info is not None else ""
    for family, modules in FAMILIES.items():
        if module in modules:
            return family
    return "other"


def _num(row: Row, key: str) -> float:
    value = row.get(key, math.nan)
    return float(value) if isinstance(value, int | float) else math.nan


def _speed(row: Row) -> float:
    """Achieved nonlinear settling time [s]; ``inf`` when it never settles or is unknown."""
    ts = _num(row, "nl_settling_s")
    return ts if math.isfinite(ts) else math.inf


def _sigma(row: Row) -> float:
    s = _num(row, "tolerated_sigma")
    return s if math.isfinite(s) else 0.0


@dataclass(frozen=True)
class Finding:
    """One statement of the overview.

    Attributes
    ----------
    key : str
        Short identifier (``fastest-tolerant``, ``limit-cycles``, ``margins``,
        ``robust-near-fastest``).
    title : str
        Heading of the finding.
    text : str
        The statement, with the numbers it rests on.
    rows : tuple of str
        Controller ids of the rows the statement is based on.
    """

    key: str
    title: str
    text: str
    rows: tuple[str, ...]


@dataclass(frozen=True)
class LimitCycle:
    """A design that limit-cycles on the worn valve.

    Attributes
    ----------
    controller : str
        Controller id.
    amplitude_mrad : float
        Limit-cycle amplitude without dither [mrad].
    dither_amplitude_mrad : float
        Amplitude with dither [mrad].
    cured : bool
        Whether dither brings the amplitude below the limit-cycle threshold.
    """

    controller: str
    amplitude_mrad: float
    dither_amplitude_mrad: float
    cured: bool


@dataclass(frozen=True)
class MarginShortfall:
    """A design below a margin guide line.

    Attributes
    ----------
    controller : str
        Controller id.
    gain_margin_dB : float
        Upper gain margin [dB].
    phase_margin_deg : float
        Phase margin [deg].
    below : tuple of str
        Which guides it misses: ``"gain"``, ``"phase"``.
    """

    controller: str
    gain_margin_dB: float
    phase_margin_deg: float
    below: tuple[str, ...]


def fastest_tolerant(rows: Sequence[Row], *, min_sigma: float = 0.10) -> Row | None:
    """The row with the shortest nonlinear settling time among those tolerating ``min_sigma``.

    Rows that never settle are left out; ``None`` when no row qualifies.
    """
    ok = [r for r in rows if _sigma(r) >= min_sigma and math.isfinite(_speed(r))]
    return min(ok, key=_speed) if ok else None


def limit_cycles(
    rows: Sequence[Row],
    *,
    threshold_mrad: float = LIMIT_CYCLE_MRAD,
) -> tuple[LimitCycle, ...]:
    """The designs whose worn-valve limit cycle exceeds ``threshold_mrad``, and whether the
    dither run brings it below."""
    found = []
    for r in rows:
        lc, lcd = _num(r, "lc_mrad"), _num(r, "lc_dither_mrad")
        if math.isfinite(lc) and lc > threshold_mrad:
            cured = bool(math.isfinite(lcd) and lcd <= threshold_mrad)
            found.append(LimitCycle(str(r["controller"]), lc, lcd, cured))
    return tuple(found)


def below_margin_guides(
    rows: Sequence[Row], *, gain_dB: float = GAIN_GUIDE_DB, phase_deg: float = PHASE_GUIDE_DEG
) -> tuple[MarginShortfall, ...]:
    """The designs with an upper gain margin below ``gain_dB`` or a phase margin below
    ``phase_deg`` (an unknown margin, ``nan``, is not counted as a shortfall)."""
    found = []
    for r in rows:
        gm, pm = _num(r, "gain_margin_dB"), _num(r, "phase_margin_deg")
        checks = (("gain", gm, gain_dB), ("phase", pm, phase_deg))
        below = tuple(name for name, value, guide in checks if value < guide)
        if below:
            found.append(MarginShortfall(str(r["controller"]), gm, pm, below))
    return tuple(found)


def most_robust_near_fastest(rows: Sequence[Row], *, within: float = 0.20) -> Row | None:
    """The row with the largest tolerated sigma among those settling within ``(1 + within)``
    times the fastest settling time (ties: the faster one); ``None`` if no row settles."""
    finite = [r for r in rows if math.isfinite(_speed(r))]
    if not finite:
        return None
    limit = (1.0 + within) * min(_speed(r) for r in finite)
    near = [r for r in finite if _speed(r) <= limit]
    return max(near, key=lambda r: (_sigma(r), -_speed(r)))


def non_dominated(rows: Sequence[Row]) -> tuple[str, ...]:
    """Controller ids not dominated in (settling time: lower, tolerated sigma: higher).

    A row is dominated when another is at least as good in both and better in one.
    """
    keep = []
    for r in rows:
        ts, sg = _speed(r), _sigma(r)
        dominated = any(
            _speed(o) <= ts and _sigma(o) >= sg and (_speed(o) < ts or _sigma(o) > sg)
            for o in rows
            if o is not r
        )
        if not dominated:
            keep.append(str(r["controller"]))
    return tuple(keep)


def _ts(row: Row) -> str:
    return f"{_speed(row) * 1e3:.0f} ms"


def findings(
    rows: Sequence[Row],
    *,
    min_sigma: float = 0.10,
    within: float = 0.20,
    threshold_mrad: float = LIMIT_CYCLE_MRAD,
) -> tuple[Finding, ...]:
    """The four findings of the overview, worded from the numbers of ``rows``."""
    out = []
    best = fastest_tolerant(rows, min_sigma=min_sigma)
    if best is None:
        text = f"No design settles and tolerates a parameter spread of {min_sigma:.0%}."
        based: tuple[str, ...] = tuple(str(r["controller"]) for r in rows)
    else:
        text = (
            f"{best['controller']} is the fastest design that tolerates at least "
            f"{min_sigma:.0%} parameter spread: it settles in {_ts(best)} on the nonlinear "
            f"plant and tolerates sigma = {_sigma(best):.3g}."
        )
        based = (str(best["controller"]),)
    out.append(
        Finding(
            "fastest-tolerant", f"Fastest design tolerating {min_sigma:.0%} spread", text, based
        )
    )

    cycles = limit_cycles(rows, threshold_mrad=threshold_mrad)
    if not cycles:
        text = f"No design limit-cycles on the worn valve (all below {threshold_mrad:g} mrad)."
    else:
        cured = [c for c in cycles if c.cured]
        stuck = [c for c in cycles if not c.cured]
        text = (
            f"{len(cycles)} design(s) limit-cycle on the worn valve (above "
            f"{threshold_mrad:g} mrad, largest {max(c.amplitude_mrad for c in cycles):.3g} "
            f"mrad). Dither cures {len(cured)} of {len(cycles)}"
        )
        if cured:
            text += (
                " ("
                + ", ".join(
                    f"{c.controller} {c.amplitude_mrad:.3g} -> {c.dither_amplitude_mrad:.3g} mrad"
                    for c in cured
                )
                + ")"
            )
        if stuck:
            text += "; not cured: " + ", ".join(
                f"{c.controller} {c.amplitude_mrad:.3g} -> {c.dither_amplitude_mrad:.3g} mrad"
                for c in stuck
            )
        text += "."
    out.append(
        Finding(
            "limit-cycles",
            "Limit cycles on the worn valve",
            text,
            tuple(c.controller for c in cycles),
        )
    )

    short = below_margin_guides(rows)
    if not short:
        text = (
            f"Every design meets the guide lines ({GAIN_GUIDE_DB:g} dB gain margin, "
            f"{PHASE_GUIDE_DEG:g} deg phase margin)."
        )
    else:
        text = (
            f"Below the guide lines ({GAIN_GUIDE_DB:g} dB, {PHASE_GUIDE_DEG:g} deg): "
            + "; ".join(
                f"{s.controller} (gain {s.gain_margin_dB:.3g} dB, phase "
                f"{s.phase_margin_deg:.3g} deg: {' and '.join(s.below)})"
                for s in short
            )
            + "."
        )
    out.append(
        Finding(
            "margins",
            "Designs below the margin guide lines",
            text,
            tuple(s.controller for s in short),
        )
    )

    robust = most_robust_near_fastest(rows, within=within)
    if robust is None:
        text, based = "No design settles on the nonlinear plant.", ()
    else:
        fastest = min((r for r in rows if math.isfinite(_speed(r))), key=_speed)
        text = (
            f"Within {within:.0%} of the fastest settling time ({fastest['controller']}, "
            f"{_ts(fastest)}), {robust['controller']} is the most robust: it tolerates "
            f"sigma = {_sigma(robust):.3g} and settles in {_ts(robust)}."
        )
        based = tuple(dict.fromkeys((str(robust["controller"]), str(fastest["controller"]))))
    out.append(
        Finding(
            "robust-near-fastest",
            f"Most robust design within {within:.0%} of the fastest",
            text,
            based,
        )
    )
    return tuple(out)
