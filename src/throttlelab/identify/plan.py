"""What a log can tell: the identifiability report (``identify --plan``) and the prior.

:func:`identifiability` works from the logs and a parameter set alone (no fit): it
simulates every log at the set (open-loop from the logged voltage, or through a known
controller from the reference, :mod:`.closed_loop`), and its sensitivity to each fitted
parameter, ``S_k = d y / d ln theta_k`` by central differences (one batch per log), gives
the Fisher information ``F = sum S^T S / sigma^2`` of the fit's residuals (angle, current
and, through a controller, voltage; each with its noise ``sigma``). From ``F``:

* the relative standard error of each parameter, ``sqrt((F^-1)_kk)`` (the parameters are
  logarithmic, so this is relative);
* the condition of ``F`` scaled to unit diagonal (1: independent directions);
* the pairs whose estimates correlate beyond :data:`PAIR_CORRELATION` (cannot be told
  apart);
* a parameter is **determined** when its relative standard error is below
  :data:`REL_SE_LIMIT` and the log resolves the time scale it acts on: ``Jx`` acts within
  the mechanical time constant ``tau_m = Jx / (kv + Kt Ke / Ra)``, and a log sampled every
  ``dt`` shows no motion faster than ``2 dt``; ``Jx`` needs ``2 dt <= tau_m / 2``. ``La``
  likewise with the electrical time constant ``La / Ra``. The support checks of the fit
  (:mod:`.support`: no motion, one direction only, too few break-aways) are folded in.

The noise is the logs' white part (``std(diff(y)) / sqrt(2)``, at least the ADC's step);
after a fit the same report is made at the fitted set (``result=``). The time-scale rule
applies to the fit on the logged voltage, which knows nothing of the input between
samples; through the controller the input is simulated at the loop's rate, and the
information alone decides.

:func:`prior_for` turns the undetermined parameters into a stated prior: held at the
initial set's value, within a factor read from the set's provenance (an identified value's
95 % interval; a cited source x/ :data:`SOURCE_FACTOR`; an assumed value x/
:data:`ASSUMED_FACTOR`). :func:`identify` (``identify(..., prior=)``) holds them there
(the MAP estimate of a parameter the data carry no information on is the prior's value)
and carries their spread into the other intervals as a held constant's;
:func:`apply_prior` reports them with the prior's interval, ``identified: false``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..controllers.base import ControllerDesign
from ..params import ThrottleParams
from ._sim import FileSimulator
from .measurements import Measurement
from .result import IdentificationResult
from .start import PLANT_COLUMN, choose_parameters, initial_values
from .support import unsupported_parameters

__all__ = [
    "ASSUMED_FACTOR",
    "PAIR_CORRELATION",
    "REL_SE_LIMIT",
    "SOURCE_FACTOR",
    "Identifiability",
    "apply_prior",
    "identifiability",
    "prior_for",
]

#: A parameter is determined when its relative standard error is below this [-].
REL_SE_LIMIT = 0.05
#: Estimates correlated beyond this cannot be told apart.
PAIR_CORRELATION = 0.95
#: 95 % factor (x and /) of a prior from a cited source (another unit of the type).
SOURCE_FACTOR = 1.5
#: 95 % factor of a prior whose provenance says "assumed".
ASSUMED_FACTOR = 3.0
_LOG_STEP = 0.02
#: provenance keys of the lumped parameters (the set stores the motor/plate split)
_PROVENANCE_KEYS = {"Kt": ("kt",), "Ke": ("ke",), "Jx": ("Jm", "Jpl"), "kv": ("k1", "k2")}


@dataclass(frozen=True)
class Identifiability:
    """What the logs determine at a parameter set (frozen).

    Attributes
    ----------
    parameters : tuple of str
        The parameters examined (the fit's).
    values : dict
        The set's value of each [SI units].
    rel_se : dict
        Relative standard error of each [-] (``inf`` where ``F`` is singular).
    condition : float
        Condition number of ``F`` scaled to unit diagonal [-].
    pairs : list of (str, str, float)
        Pairs with ``|correlation| > PAIR_CORRELATION`` and the correlation.
    determined : tuple of str
        The parameters the logs determine.
    undetermined : dict
        ``{name: reason}`` of the others.
    noise : dict
        The noise per channel the information is scaled with (``angle_rad``, ...).
    sample_time_s : float
        The logs' largest median sample interval [s].
    when : str
        ``"before the fit"`` or ``"after the fit"``.
    """

    parameters: tuple[str, ...]
    values: dict[str, float]
    rel_se: dict[str, float]
    condition: float
    pairs: list[tuple[str, str, float]]
    determined: tuple[str, ...]
    undetermined: dict[str, str]
    noise: dict[str, float]
    sample_time_s: float
    when: str
    correlation: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.eye(0))

    def words(self) -> str:
        """The report in one sentence: what the logs determine and what not, and why."""
        det = ", ".join(self.determined) or "none of the parameters"
        text = f"this log determines {det}"
        if self.undetermined:
            text += "; it does not determine " + "; ".join(
                f"{n} ({why})" for n, why in self.undetermined.items()
            )
        return text

    def as_dict(self) -> dict[str, object]:
        """JSON-ready report (relative standard errors [-], ``None`` where infinite)."""
        return {
            "when": self.when,
            "determined": list(self.determined),
            "undetermined": dict(self.undetermined),
            "rel_se": {n: (v if math.isfinite(v) else None) for n, v in self.rel_se.items()},
            "condition": self.condition if math.isfinite(self.condition) else None,
            "pairs": [{"a": a, "b": b, "correlation": r} for a, b, r in self.pairs],
            "noise": dict(self.noise),
            "sample_time_s": self.sample_time_s,
            "words": self.words(),
        }


def _white(y: np.ndarray, floor: float) -> float:
    return max(float(np.std(np.diff(y))) / math.sqrt(2.0), floor)


def _simulators(
    measurements: Sequence[Measurement], params: ThrottleParams, loop: ControllerDesign | None
) -> list[FileSimulator]:
    if loop is None:
        return [FileSimulator(m, params) for m in measurements]
    from .closed_loop import ClosedLoopSimulator

    return [ClosedLoopSimulator(m, params, design=loop) for m in measurements]


def identifiability(
    measurements: Sequence[Measurement],
    params: ThrottleParams,
    *,
    parameters: Sequence[str] | None = None,
    loop: ControllerDesign | None = None,
    result: IdentificationResult | None = None,
) -> Identifiability:
    """The identifiability report of ``measurements`` at ``params`` (module docstring).

    Parameters
    ----------
    measurements : sequence of Measurement
        The logs.
    params : ThrottleParams
        The set the sensitivity is taken at: the initial set before a fit, the fitted set
        after it.
    parameters : sequence of str, optional, keyword-only
        The parameters (default: the fit's default list for these logs).
    loop : ControllerDesign, optional, keyword-only
        Through this known controller from the reference (:mod:`.closed_loop`).
    result : IdentificationResult, optional, keyword-only
        After a fit (``params`` its fitted set): the report says so, and a fit that did not
        move from its start (``result.moved`` false) determines none of its parameters.

    Returns
    -------
    Identifiability
    """
    choice = choose_parameters(measurements, params, parameters, tie_ke_to_kt=True)
    names = [n for n in choice.names if n != "Ke" or not choice.tie_ke]
    start = initial_values(params)
    sims = _simulators(measurements, params, loop)
    s = params.sensor
    lsb_rad = s.adc_ref / 2**s.adc_bits * (params.th_max - params.th_min) / (s.v_closed - s.v_open)
    p = len(names)
    F = np.zeros((p, p))
    noise: dict[str, float] = {}
    dts = []
    for sim, m in zip(sims, measurements, strict=True):
        dt = float(np.median(np.diff(m.time_s)))
        dts.append(dt)
        base = sim.base_vector
        P = np.tile(base, (2 * p + 1, 1))
        for k, n in enumerate(names):
            for sign, row in ((1.0, 1 + 2 * k), (-1.0, 2 + 2 * k)):
                P[row, PLANT_COLUMN[n]] = start[n] * math.exp(sign * _LOG_STEP)
                if n == "Kt" and choice.tie_ke:
                    P[row, PLANT_COLUMN["Ke"]] = P[row, PLANT_COLUMN["Kt"]]
        th, cur = sim.run(P)
        channels = [("angle_rad", th, m.angle_rad, lsb_rad / math.sqrt(12.0))]
        if m.current_A is not None:
            channels.append(("current_A", cur, m.current_A, 1e-3))
        if sim.fits_voltage and sim.last_voltage is not None:
            channels.append(("voltage_V", sim.last_voltage, m.voltage_V, 1e-3))
        for label, y, meas, floor in channels:
            sigma = _white(meas, floor)
            noise[f"{m.name}:{label}"] = sigma
            S = (y[1::2] - y[2::2]) / (2 * _LOG_STEP)  # (p, K)
            F += (S @ S.T) / sigma**2
    dt_log = max(dts)
    se, corr, cond = _covariance(F)
    rel_se = {n: se[k] for k, n in enumerate(names)}
    pairs = [
        (names[a], names[b], float(corr[a, b]))
        for a in range(p)
        for b in range(a + 1, p)
        if abs(corr[a, b]) > PAIR_CORRELATION
    ]
    # the logged voltage is all the fit knows of the input between samples; through the
    # controller the input is simulated at the loop's rate
    undetermined = _time_scales(names, params, dt_log) if loop is None else {}
    support = unsupported_parameters(measurements, params)
    for n in names:
        if n in support:
            undetermined.setdefault(n, support[n])
        elif not rel_se[n] < REL_SE_LIMIT:
            partner = [b if a == n else a for a, b, _r in pairs if n in (a, b)]
            why = f"relative standard error {_pct(rel_se[n])}, above {100 * REL_SE_LIMIT:g} %"
            if partner:
                why += f"; cannot be told apart from {', '.join(partner)}"
            undetermined.setdefault(n, why)
    if result is not None and not result.moved:  # a fit that did not move determines nothing
        for n in names:
            if n in result.unidentified:
                undetermined.setdefault(n, result.unidentified[n])
    return Identifiability(
        parameters=tuple(names),
        values={n: start[n] for n in names},
        rel_se={n: float(rel_se[n]) for n in names},
        condition=cond,
        pairs=pairs,
        determined=tuple(n for n in names if n not in undetermined),
        undetermined={n: undetermined[n] for n in names if n in undetermined},
        noise=noise,
        sample_time_s=dt_log,
        when="after the fit" if result is not None else "before the fit",
        correlation=corr,
    )


def _pct(x: float) -> str:
    return f"{100 * x:.3g} %" if math.isfinite(x) else "unbounded"


def _covariance(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Standard errors, correlation and condition of the information ``F`` scaled to
    unit diagonal (a direction without information: standard error ``inf``)."""
    d = np.sqrt(np.clip(np.diag(F), 0.0, None))
    ok = d > 0
    dd = np.where(ok, d, 1.0)
    scaled = F / np.outer(dd, dd)
    scaled[~ok, :] = 0.0
    scaled[:, ~ok] = 0.0
    scaled[~ok, ~ok] = 1.0
    w = np.linalg.eigvalsh(scaled)
    cond = float(w[-1] / w[0]) if w[0] > 0 and ok.all() else math.inf
    inv = np.linalg.pinv(scaled, rcond=1e-14, hermitian=True)
    se = np.sqrt(np.clip(np.diag(inv), 0.0, None)) / dd
    se = np.where(ok & np.isfinite(se) & (cond < 1e14), se, math.inf)
    sd = np.sqrt(np.clip(np.diag(inv), 1e-300, None))
    return se, inv / np.outer(sd, sd), cond


def _time_scales(names: Sequence[str], params: ThrottleParams, dt: float) -> dict[str, str]:
    """``Jx`` and ``La`` where the logs' sampling does not resolve the time they act on."""
    lp = params.lumped()
    out = {}
    nyquist = 2.0 * dt
    if "Jx" in names:
        tau = lp["Jx"] / (lp["kv"] + lp["Kt"] * lp["Ke"] / lp["Ra"])
        if nyquist > tau / 2.0:
            out["Jx"] = (
                f"no motion faster than {1000 * nyquist:.3g} ms at a {1000 * dt:.3g} ms "
                f"sample rate; Jx acts within the mechanical time constant "
                f"{1000 * tau:.3g} ms"
            )
    if "La" in names:
        tau = lp["La"] / lp["Ra"]
        if nyquist > tau / 2.0:
            out["La"] = (
                f"no current transient faster than {1000 * nyquist:.3g} ms at a "
                f"{1000 * dt:.3g} ms sample rate; La acts within "
                f"{1000 * tau:.3g} ms"
            )
    return out


def prior_for(
    initial: ThrottleParams, names: Sequence[str], reasons: Mapping[str, str]
) -> dict[str, tuple[str, float]]:
    """``{name: (reason, factor)}``: the initial set's value of each of ``names`` as a
    stated prior, with its 95 % factor from the set's provenance (module docstring)."""
    start = initial_values(initial)
    out = {}
    for n in names:
        texts = [initial.provenance.get(k, "") for k in _PROVENANCE_KEYS.get(n, (n,))]
        text = "; ".join(t for t in texts if t) or "no provenance"
        factor = SOURCE_FACTOR
        ci = re.search(r"95 % CI ([-+0-9.eE]+) \.\. ([-+0-9.eE]+)", text)
        if ci and start[n] > 0:
            lo, hi = float(ci.group(1)), float(ci.group(2))
            factor = max(hi / start[n], start[n] / lo if lo > 0 else math.inf, 1.01)
        elif "assumed" in text.lower() or text == "no provenance":
            factor = ASSUMED_FACTOR
        why = (
            f"held at the prior {start[n]:.6g} (the initial set's: {text}), 95 % within "
            f"x/{factor:.3g}; this log does not determine it: {reasons[n]}"
        )
        out[n] = (why, float(factor))
    return out


def apply_prior(
    result: IdentificationResult, initial: ThrottleParams, prior: Mapping[str, tuple[str, float]]
) -> IdentificationResult:
    """``result`` with each prior-held parameter reported at the prior's value and
    interval (``identified: false``, its reason naming the prior)."""
    start = initial_values(initial)
    est, noise = dict(result.estimates), dict(result.noise_intervals)
    unid = dict(result.unidentified)
    notes = dict(result.params.provenance)
    for n, (why, factor) in prior.items():
        if n not in est or unid.get(n) != why:
            continue
        v = start[n]
        est[n] = (v, v / factor, v * factor)
        noise[n] = (v / factor, v * factor)
        notes[n] = f"prior (not identified): {why}"
    return replace(
        result,
        estimates=est,
        noise_intervals=noise,
        unidentified=unid,
        params=result.params.replace(provenance=notes),
    )
