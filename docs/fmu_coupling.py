"""Couple the controller-only FMU to the plant FMU in a fixed-step master (fmpy).

    throttlelab fmu --controller obs-lsf-i --settling-time 0.3 --controller-only --out ecu.fmu
    throttlelab fmu --out plant.fmu
    python docs/fmu_coupling.py ecu.fmu plant.fmu [--order controller-first|parallel]
                                [--out coupled.csv]

Runs the thesis step (``throttlelab simulate``'s ``step`` scenario: 0.2 -> 1.3 rad at 1 s,
2 s at the controller's 1 ms sample time) with the two FMUs exchanging values at every
communication point, and writes time, demand, angle and voltage per sample to the CSV.

``controller-first`` (the default) is what the simulator does at a sample: read the plant's
measured angle and current at ``t``, step the controller (its ``voltage_V`` is then the
voltage commanded at ``t``), hand that voltage to the plant and step the plant over the
sample. ``parallel`` steps both on the values of ``t`` (a Jacobi master, as a master does
that steps FMUs concurrently): the plant then gets the voltage the controller computed one
sample earlier. See docs/fmu.md.
"""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from throttlelab.scenarios import build_scenario


class Unit:
    """One co-simulation FMU (FMI 2.0 or 3.0) instantiated and initialised through fmpy."""

    def __init__(self, path: str, name: str) -> None:
        md = read_model_description(path)
        self.fmi3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(
            guid=md.guid,
            unzipDirectory=extract(path),
            instanceName=name,
            modelIdentifier=md.coSimulation.modelIdentifier,
        )
        self.fmu.instantiate()
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def real(self, name: str) -> float:
        get = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        return get([self.vr[name]])[0]

    def integer(self, name: str) -> int:
        get = self.fmu.getInt32 if self.fmi3 else self.fmu.getInteger
        return get([self.vr[name]])[0]

    def set_reals(self, **values: float) -> None:
        put = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        put([self.vr[n] for n in values], [float(x) for x in values.values()])

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def couple(
    ecu_path: str, plant_path: str, ref: np.ndarray, h: float, order: str = "controller-first"
) -> tuple[np.ndarray, np.ndarray]:
    """Run the controller FMU on the plant FMU for ``ref`` (one demand per sample of ``h``
    seconds); the plate angle at each sample [rad] and the voltage the plant got [V]."""
    ecu, plant = Unit(ecu_path, "ecu"), Unit(plant_path, "plant")
    angle, volts = np.empty(len(ref)), np.empty(len(ref))
    for j, r in enumerate(ref):
        t = j * h
        angle[j] = plant.real("angle_rad")
        # what the controller reads: the sensor, a broken wire as NaN (as the loop FMU does)
        y = math.nan if plant.integer("fault") else plant.real("measured_angle_rad")
        held = ecu.real("voltage_V")  # the controller's output at t (from its last step)
        ecu.set_reals(ref_rad=r, angle_rad=y, current_A=plant.real("current_A"))
        if order == "controller-first":
            ecu.step(t, h)
            volts[j] = ecu.real("voltage_V")  # commanded at this sample
            plant.set_reals(voltage_V=volts[j])
            plant.step(t, h)
        else:  # parallel: both step on the values at t
            volts[j] = held
            plant.set_reals(voltage_V=held)
            ecu.step(t, h)
            plant.step(t, h)
    ecu.close()
    plant.close()
    return angle, volts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ecu", help="the controller-only FMU (--controller-only)")
    parser.add_argument("plant", help="the plant FMU")
    parser.add_argument(
        "--order",
        choices=("controller-first", "parallel"),
        default="controller-first",
        help="the master's step order",
    )
    parser.add_argument("--out", default="coupled.csv", help="CSV to write")
    args = parser.parse_args(argv)
    sc = build_scenario("step")
    angle, volts = couple(args.ecu, args.plant, sc.ref, sc.sample_time_s, args.order)
    with open(args.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time_s", "ref_rad", "angle_rad", "voltage_V"])
        for j in range(sc.n_samples):
            w.writerow(
                [repr(float(x)) for x in (j * sc.sample_time_s, sc.ref[j], angle[j], volts[j])]
            )
    print(
        f"{args.order}: {sc.n_samples} samples, angle at 2 s {angle[-1]:.4f} rad, wrote {args.out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
