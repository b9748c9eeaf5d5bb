"""A plant FMU (FMI 2.0 co-simulation) behind ehb's plant contract, through fmpy.

``FmuPlant(path)`` meets :class:`ehb.plant.PlantLike`: ``dt_s``,
``reset(pressure_mpa)`` and ``step(motor_pwm, valve_pwm) -> PlantReading``, so
``ehb.sim.simulate(..., plant=FmuPlant(path))`` runs any of ehb's controllers
against it (``ehb simulate --plant-fmu``). Each ``step`` sets the two inputs,
advances the FMU one communication step of ``dt_s`` (the plant tick, 1 ms) and
reads the outputs.

Variables, by ehb's names (``ROLES``), found in the FMU under the same names
unless ``mapping`` says otherwise (``--map pressure_mpa=p_wheel``):
``motor_pwm``, ``valve_pwm`` (inputs), ``pressure_mpa`` (the measured pressure,
an output; required), ``pressure_true_mpa`` and ``motor_current_a`` (outputs,
used when present). On ``reset(p)`` the FMU is reset and initialised, with its
``initial_pressure_mpa`` parameter set to ``p`` where it has one; parameters
given in ``start_values`` are set at each initialisation.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

from ehb.fmi import require_fmi
from ehb.plant.contract import PlantReading

#: ehb's name -> (causality wanted, required)
ROLES: dict[str, tuple[str, bool]] = {
    "motor_pwm": ("input", True),
    "valve_pwm": ("input", True),
    "pressure_mpa": ("output", True),
    "pressure_true_mpa": ("output", False),
    "motor_current_a": ("output", False),
    "initial_pressure_mpa": ("parameter", False),
}


def parse_map(items: list[str] | None) -> dict[str, str]:
    """``["pressure_mpa=p_wheel"]`` -> ``{"pressure_mpa": "p_wheel"}``, names checked."""
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, variable = item.partition("=")
        name, variable = name.strip(), variable.strip()
        if not sep or not name or not variable:
            raise ValueError(f"--map {item!r}: write NAME=VARIABLE, e.g. pressure_mpa=p_wheel")
        if name not in ROLES:
            raise ValueError(f"--map {item!r}: {name!r} is not one of {', '.join(ROLES)}")
        out[name] = variable
    return out


class FmuPlant:
    """A co-simulation plant FMU stepped at ``dt_s`` behind the plant contract."""

    def __init__(self, path: str | Path, mapping: dict[str, str] | None = None,
                 dt_s: float = 1e-3, start_values: dict[str, float] | None = None) -> None:
        require_fmi()
        from fmpy import extract, read_model_description

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"plant FMU {path} does not exist")
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"the FMU's step dt_s must be > 0, got {dt_s}")
        try:
            md = read_model_description(str(path))
        except Exception as exc:        # fmpy raises zip, XML and schema errors alike
            raise ValueError(f"{path} is not a readable FMU: {exc}") from None
        if md.fmiVersion != "2.0":
            raise ValueError(f"{path} is FMI {md.fmiVersion}; ehb needs an FMI 2.0 "
                             "co-simulation FMU")
        if md.coSimulation is None:
            raise ValueError(f"{path} is a model-exchange FMU only; ehb needs an FMI 2.0 "
                             "co-simulation FMU (export it for co-simulation)")
        mapping = dict(mapping or {})
        by_name = {v.name: v for v in md.modelVariables}
        self.vr: dict[str, int] = {}
        for role, (causality, required) in ROLES.items():
            name = mapping.get(role, role)
            v = by_name.get(name)
            if v is None:
                if required or role in mapping:
                    have = sorted(x.name for x in md.modelVariables if x.causality == causality)
                    raise ValueError(
                        f"plant FMU {path.name} has no variable {name!r} for {role} (its "
                        f"{causality}s: {', '.join(have) or 'none'}); name one with "
                        f"--map {role}=VARIABLE")
                continue
            if v.type != "Real":
                raise ValueError(f"plant FMU variable {name!r} ({role}) is {v.type}; "
                                 "ehb needs a Real")
            if causality == "input" and v.causality != "input":
                raise ValueError(f"plant FMU variable {name!r} ({role}) must be an input, "
                                 f"is {v.causality}")
            self.vr[role] = v.valueReference
        self.start_vr: dict[int, float] = {}       # Real parameters
        self.start_int: dict[int, int] = {}        # Integer parameters
        for name, value in (start_values or {}).items():
            v = by_name.get(name)
            if v is not None and v.type == "Real":
                self.start_vr[v.valueReference] = float(value)
            elif v is not None and v.type == "Integer":
                self.start_int[v.valueReference] = int(value)
        self.path, self.dt_s = path, float(dt_s)
        self._md = md
        self._dir = extract(str(path))
        self._fmu: Any = None
        self._k = 0

    def reset(self, pressure_mpa: float = 0.0) -> None:
        """The FMU reset (instantiated the first time) and initialised at ``pressure_mpa``."""
        from fmpy.fmi2 import FMU2Slave

        if self._fmu is None:
            self._fmu = FMU2Slave(guid=self._md.guid, unzipDirectory=self._dir,
                                  modelIdentifier=self._md.coSimulation.modelIdentifier,
                                  instanceName="ehb_plant")
            self._fmu.instantiate()
        else:
            self._fmu.reset()
        fmu = self._fmu
        fmu.setupExperiment(startTime=0.0)
        starts = dict(self.start_vr)
        if "initial_pressure_mpa" in self.vr:
            starts[self.vr["initial_pressure_mpa"]] = float(pressure_mpa)
        if starts:
            fmu.setReal(list(starts), list(starts.values()))
        if self.start_int:
            fmu.setInteger(list(self.start_int), list(self.start_int.values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._k = 0
        self._out = [self.vr[r] for r in ("pressure_mpa", "pressure_true_mpa",
                                          "motor_current_a") if r in self.vr]

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
        """One tick of ``dt_s``: the measured pressure, and the true one and the current if any."""
        if self._fmu is None:
            self.reset()
        fmu = self._fmu
        fmu.setReal([self.vr["motor_pwm"], self.vr["valve_pwm"]],
                    [float(motor_pwm), float(valve_pwm)])
        status = fmu.doStep(currentCommunicationPoint=self._k * self.dt_s,
                            communicationStepSize=self.dt_s)
        self._k += 1
        if status not in (0, None):
            raise RuntimeError(f"plant FMU {self.path.name}: doStep failed at "
                               f"t = {self._k * self.dt_s:g} s (status {status})")
        values = iter(fmu.getReal(self._out))
        measured = next(values)
        true = next(values) if "pressure_true_mpa" in self.vr else math.nan
        current = next(values) if "motor_current_a" in self.vr else math.nan
        return PlantReading(float(measured), float(true), float(current))

    def close(self) -> None:
        """Free the FMU and remove its extracted files."""
        if self._fmu is not None:
            self._fmu.terminate()
            self._fmu.freeInstance()
            self._fmu = None
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
