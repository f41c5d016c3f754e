"""A rig run as files: the MDF4 log (one channel per signal, with units) and the CSV beside it.

The MDF4 file holds the channels of :data:`throttlelab.rig.run.CHANNELS` on the ECU's
sample clock, the run's metadata and whether it ran to its end; ``identify`` and
``validate`` read it as they read a CSV measurement (``angle_rad``, ``voltage_V``,
``current_A``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .run import CHANNELS, RigRun

__all__ = ["read_run", "run_measurement", "write_run"]


def write_run(run: RigRun, path: str | Path) -> Path:
    """Write ``run`` as an MDF4 file (atomically: complete or not there at all)."""
    from ..logs.mdf4 import write_mdf4

    channels = run.channels()
    meta = {
        "experiment": run.name,
        "sample_time_s": f"{run.sample_time_s:g}",
        "controller": run.controller or "",
        "settling_time_s": "" if run.settling_time_s is None else f"{run.settling_time_s:g}",
        **run.meta,
    }
    return write_mdf4(
        path,
        time_s=run.time_s,
        channels=channels,
        units={k: CHANNELS[k][0] for k in channels},
        comments={k: CHANNELS[k][1] for k in channels},
        meta=meta,
        complete=run.complete,
        reason=run.reason,
    )


def read_run(path: str | Path) -> RigRun:
    """Read an MDF4 file written by :func:`write_run` back as a :class:`RigRun`."""
    from ..logs.mdf4 import read_mdf4

    log = read_mdf4(path)
    meta = dict(log.meta)
    ch = log.channels
    settling = meta.pop("settling_time_s", "")
    return RigRun(
        name=meta.pop("experiment", Path(path).stem),
        sample_time_s=float(meta.pop("sample_time_s", "0.001")),
        time_s=log.time_s,
        angle_rad=ch["angle_rad"],
        voltage_V=ch["voltage_V"],
        current_A=ch["current_A"],
        sensor_V=ch["sensor_V"],
        mode=ch["mode"],
        faults=ch["faults"],
        ref_rad=ch.get("ref_rad"),
        controller=meta.pop("controller", "") or None,
        settling_time_s=float(settling) if settling else None,
        complete=log.complete,
        reason=log.reason,
        meta=meta,
    )


def run_measurement(run: RigRun, *, meta: dict[str, str] | None = None):
    """The run as an identification :class:`~throttlelab.identify.Measurement`."""
    from ..identify.measurements import Measurement

    return Measurement(
        name=f"{run.name}.csv",
        time_s=run.time_s,
        voltage_V=run.voltage_V,
        angle_rad=run.angle_rad,
        current_A=np.asarray(run.current_A),
        meta={"source": "throttlelab rig", **run.meta, **(meta or {})},
    )
