"""What the studio exports: the design as JSON, its C code as a zip, the run as CSV, the
active parameter set as TOML, and the pinned designs as the comparison report.

Each export is written by the API function the command line uses
(``ControllerDesign.gains``/``DesignRecord.as_dict`` as ``throttlelab design --json``,
:func:`throttlelab.codegen.generate_c` as ``throttlelab codegen``, ``SimResult.to_csv``
as ``throttlelab simulate --out``, :func:`throttlelab.report.compare` and
:func:`throttlelab.report.write_report` as ``throttlelab compare``), so an exported file
equals the file the printed command writes.
"""

from __future__ import annotations

import io
import json
import math
import tempfile
import zipfile
from pathlib import Path
from typing import Any

from ..params import ThrottleParams

__all__ = [
    "c_zip",
    "comparison_report",
    "design_json",
    "pin_params",
    "report_refusal",
    "run_csv",
]


def _finite(value: Any) -> Any:
    """inf/nan as None, numpy values as Python numbers (JSON), recursively."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return [[float(v.real), float(v.imag)] for v in value.ravel()]
        return _finite(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def design_json(step, *, params_name: str, cli: list[str]) -> str:
    """The design as JSON: controller, spec, gains, design record and step measures.

    ``step`` is a :class:`~throttlelab.studio.compute.StepOutcome`; ``cli`` the commands
    that reproduce it.
    """
    out = {
        "controller": step.controller,
        "params": params_name,
        "spec": step.spec,
        "gains": step.gains,
        "info": step.record,
        "measures": step.measures,
        "reproduce": cli,
    }
    return json.dumps(_finite(out), indent=2) + "\n"


def c_zip(design, params: ThrottleParams) -> bytes:
    """The generated C module (``NAME.h``, ``NAME.c`` of ``throttlelab codegen``) as a zip."""
    from ..codegen import generate_c

    files = generate_c(design, params)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, text in files.items():
            z.writestr(name, text)
    return buf.getvalue()


def run_csv(result) -> str:
    """The run as the CSV of ``throttlelab simulate --out`` (``SimResult.to_csv``)."""
    with tempfile.TemporaryDirectory(prefix="throttlelab-studio-") as tmp:
        path = Path(tmp) / "run.csv"
        result.to_csv(path)
        return path.read_text(encoding="utf-8")


def report_refusal(pins) -> str | None:
    """Why the pinned designs cannot go into the report (None when they can).

    Each pin is reported with its whole specification (``compare(spec=...)``), but the
    comparison's scenarios are sampled at 1 ms, so a pin at another sample time is refused.
    """
    from ..report.assess import REPORT_SAMPLE_TIME_S

    if not pins:
        return "pin at least one design first"
    for pin in pins:
        h = pin.design.spec_kwargs()["sample_time_s"]
        if h != REPORT_SAMPLE_TIME_S:
            return (
                f"pin {pin.label}: the comparison report (throttlelab compare) runs its "
                f"scenarios at {REPORT_SAMPLE_TIME_S * 1e3:g} ms; this pin's sample time "
                f"is {h * 1e3:g} ms"
            )
    return None


def pin_params(params: ThrottleParams, friction: str | None) -> ThrottleParams:
    """The valve a pin is reported on: ``params`` with its friction model replaced by the
    pin's law (``stick-slip``, ``karnopp``, ``lugre``, ``none``; None: the set's own).

    Every nonlinear run of the pin's row (steps, worn valve, Monte Carlo, faults, drive
    cycle) then uses the law the pin was made with, as ``SimOptions(friction=law)`` does
    on the page; the design does not depend on it.
    """
    if friction is None or friction == params.model:
        return params
    return params.replace(model=friction)


def comparison_report(
    params: ThrottleParams, pins: list[tuple], *, n: int = 40, seed: int = 1
) -> str:
    """The report ``throttlelab compare`` writes, for the pinned designs: ``index.html``.

    Parameters
    ----------
    pins : list of (label, controller id, specification[, friction law])
        The pinned designs, each with its whole specification (the keywords of
        :class:`~throttlelab.controllers.DesignSpec`: settling time, sample time, pole
        ratio, ...); the label (``pi#1``) names the row, so two pins of one id stay apart.
        The optional fourth item is the friction law the pin was made with
        (``DesignState.friction``; None or absent: the set's own): its row is simulated
        with that law (:func:`pin_params`) and its notes name it.
    n : int
        Monte Carlo runs per design (the tolerated-sigma search uses n / 4, at least 50).
    seed : int
        Seed of the Monte Carlo draws and the drive cycle.

    Returns
    -------
    str
        The HTML page (plots embedded), as ``compare`` writes it.
    """
    from ..report import Comparison, compare, write_report

    rows, notes, runs, elapsed = [], {}, {}, 0.0
    for label, cid, spec, *law in pins:
        friction = law[0] if law else None
        valve = pin_params(params, friction)
        rest = {k: v for k, v in spec.items() if k != "settling_time_s"}
        ts = float(spec["settling_time_s"])
        comp = compare(valve, settling_time_s=ts, n=n, seed=seed, controllers=(cid,), spec=rest)
        row = dict(comp.rows[0], controller=label)
        rows.append(row)
        given = ", ".join(f"{k} = {v:g}" for k, v in sorted(spec.items()))
        own = "" if friction is None else " (the pin's)"
        notes[label] = [f"{cid}: {given}", f"friction law: {valve.model}{own}", *comp.notes[cid]]
        runs[label] = comp.runs[cid]
        elapsed += comp.elapsed_s
    settings = {"params": params.name, "n": n, "sigma": 0.05, "seed": seed, "settling_time_s": None}
    merged = Comparison(tuple(rows), notes, runs, settings, elapsed)
    with tempfile.TemporaryDirectory(prefix="throttlelab-studio-") as tmp:
        write_report(merged, tmp)
        return (Path(tmp) / "index.html").read_text(encoding="utf-8")
