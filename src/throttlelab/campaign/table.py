"""The sweep as one typed Parquet table (pyarrow, imported on use).

One row per grid point; the columns are the :class:`~throttlelab.campaign.assess.SweepRow`
fields then ``pareto``, typed (string, float64, int64, bool; null where a measure was not
computed), units in the names, each field's definition in its Arrow field metadata
(``definition``). The schema metadata key ``throttlelab.sweep`` holds the settings as JSON
(the grid, seed, sigma, n, the valves with file name and SHA-256, the robustness objective
of the Pareto view, the throttlelab version). Nothing in it depends on the wall clock or
on the executor, so the same sweep gives the same bytes.

The measures carry the comparison report's column names (``nl_settling_s``,
``nl_peak_V``, ``nl_saturation_ms``, ...). Tables written before they did name five of them
otherwise (:data:`RENAMED_COLUMNS`); :func:`read_sweep` reads a table of either kind under
the current names.

pyarrow comes with the ``distributed`` extra; without it :func:`require_pyarrow` raises
:class:`ModuleNotFoundError` saying what to install.
"""

from __future__ import annotations

import io
import json
import types
import typing
from dataclasses import fields
from pathlib import Path
from typing import Any

from .assess import SweepRow
from .run import SweepResult

__all__ = [
    "COLUMNS",
    "METADATA_KEY",
    "RENAMED_COLUMNS",
    "arrow_table",
    "parquet_bytes",
    "read_sweep",
    "require_pyarrow",
]

#: the schema metadata key of the settings (JSON)
METADATA_KEY = b"throttlelab.sweep"
#: what to install for the Parquet table
INSTALL_HINT = 'pip install -e ".[distributed]"'

#: column -> definition (units in the names: _s seconds, _V volts, _mrad milliradians, ...)
DEFINITIONS: dict[str, str] = {
    "index": "position of the point in the grid",
    "controller": "controller id of the registry",
    "valve": "file name of the valve's parameter file (default.toml: the built-in set)",
    "valve_sha256": "SHA-256 of the valve's parameter file",
    "settling_spec_s": "settling-time specification of the design [s]",
    "pole_ratio": "pole ratio of the design; null: the controller's default or not a tunable",
    "friction_scale": "factor on static and Coulomb friction of the assessed plant",
    "mc_sigma": "relative parameter spread of the Monte Carlo",
    "mc_n": "Monte Carlo runs (and runs per tolerated-sigma trial)",
    "mc_seed": "seed of the Monte Carlo draws (the same for every point)",
    "status": "ok, partial (no margins), design-failed or assessment-failed",
    "reason": "why the point could not be designed or fully assessed",
    "note": "remarks: pole ratio not applicable, partial placement, warnings",
    "gains_json": "the design's parameter vector, name -> value, as JSON",
    "design_settling_time_s": "settling time of the designed loop on the linear model [s]",
    "lin_settling_s": "5 % settling time of a 0.1 rad step on the linear plant [s]",
    "lin_overshoot_pct": "overshoot of the linear 0.1 rad step [% of the step]",
    "nl_settling_s": "5 % settling time of the design step 0.2 -> 1.3 rad on the "
                     "nonlinear plant [s] (speed; inf: never settles)",
    "nl_overshoot_pct": "overshoot of the nonlinear design step [% of the step]",
    "nl_sse_mrad": "steady-state error of the nonlinear design step [mrad]",
    "nl_peak_V": "largest motor voltage of the nonlinear design step [V] (effort)",
    "nl_saturation_ms": "time at the supply limit in the nonlinear design step [ms] (effort)",
    "nl_oscillation_mrad": "half peak-to-peak angle in the second half after the step [mrad]",
    "nl_limit_cycle": "a sustained oscillation (>= 2 cycles, >= 1 mrad) in that window",
    "mc_pass_fraction": "fraction of Monte Carlo runs passing the robustness criterion",
    "mc_settled_fraction": "fraction of Monte Carlo runs that settle",
    "mc_settling_p5_s": "5 % percentile of the Monte Carlo settling times [s]",
    "mc_settling_median_s": "median of the Monte Carlo settling times [s]",
    "mc_settling_p95_s": "95 % percentile of the Monte Carlo settling times [s]",
    "tolerated_sigma": "largest parameter spread at which the runs still pass (--tolerated)",
    "gain_margin_dB": "factor on the loop gain before instability [dB]",
    "gain_margin_low_dB": "factor below 1 on the loop gain before instability [dB]",
    "phase_margin_deg": "phase lag at the crossover before instability [deg]",
    "delay_margin_s": "extra loop delay before instability [s]",
    "delay_margin_samples": "extra loop delay before instability [whole samples]",
    "modulus_margin": "smallest distance of the loop's Nyquist curve from -1",
    "dist_sensitivity_dB": "peak of |angle / disturbance torque| [dB rad/N m]",
    "margin_method": "closed-loop eigenvalues (LTI) or simulation (sliding mode)",
    "pareto": "non-dominated on speed, robustness and effort within its friction scale",
}  # fmt: skip

#: old column name -> current name, for sweep tables written before the sweep took the
#: comparison report's names (issue 27)
RENAMED_COLUMNS: dict[str, str] = {
    "lin_settling_time_s": "lin_settling_s",
    "nl_settling_time_s": "nl_settling_s",
    "nl_steady_state_error_mrad": "nl_sse_mrad",
    "nl_peak_voltage_V": "nl_peak_V",
    "nl_saturation_time_s": "nl_saturation_ms",
}
#: old column name -> factor from its unit to the current column's (seconds -> ms)
_RESCALED: dict[str, float] = {"nl_saturation_time_s": 1e3}


def _kind(hint: Any) -> str:
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    base = next(a for a in args if a is not type(None))
    return {str: "string", float: "float64", int: "int64", bool: "bool"}[base]


_HINTS = typing.get_type_hints(SweepRow)

#: (column, Arrow type name, definition), in table order
COLUMNS: tuple[tuple[str, str, str], ...] = (
    *((f.name, _kind(_HINTS[f.name]), DEFINITIONS[f.name]) for f in fields(SweepRow)),
    ("pareto", "bool", DEFINITIONS["pareto"]),
)


def require_pyarrow():
    """The pyarrow module; ModuleNotFoundError naming the extra when it is missing."""
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise ModuleNotFoundError(
            f"the sweep table needs pyarrow, which is not installed: {INSTALL_HINT}"
        ) from None
    return pyarrow


def metadata(result: SweepResult) -> dict[str, Any]:
    """The settings stored under :data:`METADATA_KEY` (JSON-ready)."""
    from .. import __version__

    return {
        **result.settings,
        "robustness_objective": result.robustness,
        "throttlelab_version": __version__,
    }


def arrow_table(result: SweepResult):
    """The sweep as a ``pyarrow.Table`` (schema of :data:`COLUMNS`, settings in metadata)."""
    pa = require_pyarrow()
    cols = result.columns()
    arrays, schema = [], []
    for name, kind, definition in COLUMNS:
        typ = getattr(pa, "bool_" if kind == "bool" else kind)()
        arrays.append(pa.array(cols[name], type=typ))
        schema.append(pa.field(name, typ, metadata={"definition": definition}))
    meta = {METADATA_KEY: json.dumps(metadata(result), sort_keys=True).encode()}
    return pa.Table.from_arrays(arrays, schema=pa.schema(schema, metadata=meta))


def parquet_bytes(result: SweepResult) -> bytes:
    """The Parquet file of :func:`arrow_table`, in memory."""
    require_pyarrow()
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(arrow_table(result), buf)
    return buf.getvalue()


def read_sweep(path: str | Path):
    """The sweep table of a Parquet file, under the current column names.

    A table written by an earlier version has its columns of :data:`RENAMED_COLUMNS`
    renamed, the time in saturation converted from seconds to milliseconds
    (``nl_saturation_time_s`` x 1e3 -> ``nl_saturation_ms``) and their definitions
    (field metadata) replaced by the current ones; a current table is returned as read.
    The settings (schema metadata :data:`METADATA_KEY`) are kept.

    Parameters
    ----------
    path : str or Path
        A ``.parquet`` file written by ``throttlelab sweep`` (:func:`parquet_bytes`).

    Returns
    -------
    pyarrow.Table
        ``.to_pandas()`` or ``.to_pylist()`` for a data frame or rows.

    Raises
    ------
    ValueError
        Naming the file: not a Parquet file, not a sweep table (no :data:`METADATA_KEY`),
        or a column under both its old and its current name.
    FileNotFoundError
        No such file.
    """
    pa = require_pyarrow()
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        table = pq.read_table(path)
    except pa.ArrowInvalid as exc:
        raise ValueError(f"{path}: not a Parquet file ({exc})") from None
    if METADATA_KEY not in (table.schema.metadata or {}):
        raise ValueError(f"{path}: not a sweep table (no {METADATA_KEY.decode()} metadata)")
    names = table.schema.names
    for old, new in RENAMED_COLUMNS.items():
        if old in names and new in names:
            raise ValueError(f"{path}: column {new!r} is there under its old name {old!r} too")
    arrays, schema = [], []
    for name, column, fld in zip(names, table.columns, table.schema, strict=True):
        if name in RENAMED_COLUMNS:
            new = RENAMED_COLUMNS[name]
            if name in _RESCALED:
                column = pc.multiply(column, pa.scalar(_RESCALED[name], fld.type))
            meta = {**(fld.metadata or {}), b"definition": DEFINITIONS[new].encode()}
            fld = pa.field(new, fld.type, nullable=fld.nullable, metadata=meta)
        arrays.append(column)
        schema.append(fld)
    return pa.Table.from_arrays(arrays, schema=pa.schema(schema, metadata=table.schema.metadata))
