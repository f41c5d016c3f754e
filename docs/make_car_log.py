"""Write the worked example of docs/field_logs.md: a valve under the ECU's closed loop.

The virtual ECU's core (:class:`throttlelab.stepper.LoopStepper` through
:func:`throttlelab.identify.ecu_log.ecu_log`: the ADC with 2 mV noise, the current with
10 mA noise, the controller obs-lsf-i designed on the default set) runs a valve that is
not the default set (the "car valve" below) over 20 s of the seeded drive cycle, at 1 kHz.
Two MDF4 files are written with vendor-like names and units, as a calibration tool logs
them:

* ``car_1ms.mf4``: group 0 at 1 ms: ``ThrPos`` [deg], ``ThrPosDes`` [deg], ``I_Motor``
  [mA], ``PWM_Duty`` [%] (the H-bridge duty, signed); group 1 at 100 ms: ``UBatt`` [V];
* ``car_10ms.mf4``: the same channels, group 0 at 10 ms.

    python docs/make_car_log.py OUT_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from asammdf import MDF, Signal

import throttlelab as tl
from throttlelab.controllers import design
from throttlelab.identify.ecu_log import ecu_log
from throttlelab.scenarios import drive_cycle_demand

BATTERY_V = 12.0


def car_valve() -> tl.ThrottleParams:
    """The valve in the car: 8 % stronger motor, 10 % heavier, spring and friction off."""
    p = tl.default_params()
    lp = p.lumped()
    factors = {
        "Kt": 1.08,
        "Ke": 1.08,
        "Jx": 1.1,
        "ks": 0.92,
        "T_preload": 1.05,
        "T_coulomb": 1.12,
        "T_static": 1.12,
    }
    return p.with_lumped(**{n: lp[n] * f for n, f in factors.items()})


def write(out: Path) -> list[Path]:
    """Run the loop and write both files into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    d = design("obs-lsf-i", tl.default_params())
    ref = drive_cycle_demand(20.0, 1e-3, seed=7)
    paths = []
    for every, name in ((1, "car_1ms.mf4"), (10, "car_10ms.mf4")):
        m = ecu_log(
            car_valve(), d, ref, seed=11, noise_V=0.002, current_noise_A=0.01, log_every=every
        )
        t = m.time_s
        t_batt = np.arange(0.0, t[-1] + 1e-9, 0.1)
        mdf = MDF(version="4.10")
        mdf.append(
            [
                Signal(np.degrees(m.angle_rad), t, name="ThrPos", unit="deg"),
                Signal(np.degrees(m.reference_rad), t, name="ThrPosDes", unit="deg"),
                Signal(1000.0 * m.current_A, t, name="I_Motor", unit="mA"),
                Signal(100.0 * m.voltage_V / BATTERY_V, t, name="PWM_Duty", unit="%"),
            ],
            comment=f"ETC raster {1000 * (t[1] - t[0]):g} ms",
        )
        mdf.append(
            [Signal(np.full(t_batt.size, BATTERY_V), t_batt, name="UBatt", unit="V")],
            comment="battery 100 ms",
        )
        path = out / name
        mdf.save(path, overwrite=True)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in write(Path(sys.argv[1] if len(sys.argv) > 1 else ".")):
        print(f"wrote {p}")
