"""A small FMI 2.0 co-simulation master (fmpy): ehb's controller FMU around a plant FMU.

It steps both FMUs at the plant tick ``dt_s`` (1 ms) in the order of the
block diagram (Gauss-Seidel): read the plant's measured pressure, set the
controller's inputs (reference and measurement; the pedal chain's travel and
speed on pedal maneuvers), step the controller, pass its PWM to the plant, step
the plant. The controller FMU computes a new command only at its own 10 ms
instants, so this is the loop of ``ehb simulate``; the test suite checks that the
two give the same pressure.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ehb.fmi import require_fmi
from ehb.params import PlantParams
from ehb.pedal.chain import pedal_chain
from ehb.sim.maneuvers import Maneuver


@dataclass(frozen=True)
class CosimResult:
    """Per plant tick: ``t`` s, ``pressure_ref``, ``pressure`` (true), ``pressure_measured`` MPa,
    ``motor_pwm``, ``valve_pwm`` (the commands applied from ``t[k]``)."""

    t: np.ndarray
    pressure_ref: np.ndarray
    pressure: np.ndarray
    pressure_measured: np.ndarray
    motor_pwm: np.ndarray
    valve_pwm: np.ndarray


class _Fmu:
    """One FMU instance through fmpy, its variables by name."""

    def __init__(self, path: Path, name: str) -> None:
        require_fmi()
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        if md.coSimulation is None:
            raise ValueError(f"{path} is not a co-simulation FMU")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()

    def init(self, reals: dict[str, float], ints: dict[str, int] | None = None) -> None:
        """Initialise, with the start values of those of these variables it has."""
        self.fmu.setupExperiment(startTime=0.0)
        known = {k: v for k, v in reals.items() if k in self.vr}
        if known:
            self.fmu.setReal([self.vr[k] for k in known], list(known.values()))
        whole = {k: v for k, v in (ints or {}).items() if k in self.vr}
        if whole:
            self.fmu.setInteger([self.vr[k] for k in whole], list(whole.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, *names: str) -> list[float]:
        return list(self.fmu.getReal([self.vr[n] for n in names]))

    def step(self, t: float, h: float) -> None:
        status: Any = self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        if status not in (0, None):
            raise RuntimeError(f"doStep failed at t = {t:g} s (status {status})")

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def cosimulate(plant_fmu: str | Path, controller_fmu: str | Path, maneuver: Maneuver,
               params: PlantParams | None = None, seed: int = 0,
               dt_s: float = 1e-3) -> CosimResult:
    """Run ``maneuver`` with the controller FMU closing the loop around the plant FMU.

    ``params`` gives the pedal sensor of pedal maneuvers (as in ``ehb simulate``);
    ``seed`` the pedal sensor's and, where the plant FMU has a ``seed``
    parameter, its pressure sensor's noise.
    """
    p = params if params is not None else PlantParams()
    n = round(maneuver.duration_s / dt_s)
    t = np.arange(n + 1) * dt_s
    pedal = (pedal_chain(maneuver.pedal, t, p.sensor, dt_s, seed=seed)
             if maneuver.pedal is not None else None)
    ref = pedal.reference_mpa if pedal is not None else maneuver.reference(t)
    p0 = float(ref[0]) if pedal is not None else maneuver.initial_pressure_mpa
    y = np.empty(n + 1)
    y_meas = np.empty(n + 1)
    um = np.zeros(n + 1)
    uv = np.zeros(n + 1)
    plant = _Fmu(Path(plant_fmu), "plant")
    try:
        ctrl = _Fmu(Path(controller_fmu), "controller")
        try:
            plant.init({"initial_pressure_mpa": p0}, {"seed": seed})
            ctrl.init({})
            y_meas[0], y[0] = plant.get("pressure_mpa", "pressure_true_mpa")
            for k in range(n):
                tk = float(t[k])
                inputs = {"pressure_ref_mpa": ref[k], "pressure_mpa": y_meas[k]}
                if pedal is not None:
                    inputs |= {"pedal_travel_mm": pedal.travel_mm[k],
                               "pedal_speed_mm_s": pedal.speed_mm_s[k]}
                ctrl.set(**inputs)                                   # sensor -> controller
                ctrl.step(tk, dt_s)
                um[k], uv[k] = ctrl.get("motor_pwm", "valve_pwm")     # controller -> PWM
                plant.set(motor_pwm=um[k], valve_pwm=uv[k])           # PWM -> plant
                plant.step(tk, dt_s)
                y_meas[k + 1], y[k + 1] = plant.get("pressure_mpa", "pressure_true_mpa")
            um[n], uv[n] = um[n - 1], uv[n - 1]
        finally:
            ctrl.close()
    finally:
        plant.close()
    return CosimResult(t=t, pressure_ref=ref, pressure=y, pressure_measured=y_meas,
                       motor_pwm=um, valve_pwm=uv)
