"""The ehb plant as an FMI 2.0 co-simulation slave (pythonfmu); ``ehb fmu export plant``.

This file is copied into the FMU and run by the FMU's host through pythonfmu,
so the host needs a Python with ehb installed (README, "FMI co-simulation").

Variables (units in the model description):

* inputs ``motor_pwm``, ``valve_pwm``: PWM duties in [0, 1], held over each step;
* outputs ``pressure_mpa`` (the pressure sensor's reading), ``pressure_true_mpa``,
  ``motor_current_a``, ``motor_speed_rad_s``;
* parameters: every value of ``ehb params`` under its dotted name
  (``wheel.bulk_modulus_pa``), with its unit and reason; ``seed`` (sensor noise)
  and ``initial_pressure_mpa`` (the state the plant starts settled at).

The plant steps at its tick ``solver.plant_dt_s`` (1 ms by default); a
communication step must be a whole number of ticks. The defaults of the
parameters are those the FMU was exported with (``ehb_params.toml`` among its
resources, else the library's).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

from ehb.fmi.description import complete
from ehb.params import PlantParams
from ehb.plant.model import Plant
from ehb.plant.sensors import PressureSensor
from ehb.plant.trace import PlantTrace

#: the file of parameter defaults among the FMU's resources
PARAMS_FILE = "ehb_params.toml"
#: output name -> unit
OUTPUTS = {"pressure_mpa": "MPa", "pressure_true_mpa": "MPa", "motor_current_a": "A",
           "motor_speed_rad_s": "rad/s"}


class EhbPlant(Fmi2Slave):
    """The motor-pump EHB plant of Xiong et al. (2018), its pressure sensor behind it."""

    author = "ehb"
    description = ("Motor-pump electro-hydraulic brake plant (Xiong et al. 2018, eqs 1-8) "
                   "with its pressure sensor; inputs PWM duties, outputs pressures in MPa")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        found = Path(self.resources or ".") / PARAMS_FILE
        self._defaults = PlantParams.from_toml(found) if found.is_file() else PlantParams()
        self._values: dict[str, Any] = {}
        self._units: dict[str, str] = {}
        self.motor_pwm = 0.0
        self.valve_pwm = 0.0
        self.seed = 0
        self.initial_pressure_mpa = 0.0
        for name in ("motor_pwm", "valve_pwm"):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description="PWM duty in [0, 1]"))
            self._units[name] = "1"
        self.pressure_mpa = self.pressure_true_mpa = 0.0
        self.motor_current_a = self.motor_speed_rad_s = 0.0
        for name, unit in OUTPUTS.items():
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))
            self._units[name] = unit
        self.register_variable(Integer("seed", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="seed of the pressure sensor's noise"))
        self.register_variable(Real("initial_pressure_mpa", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="pressure the plant starts settled at"))
        self._units["initial_pressure_mpa"] = "MPa"
        for name, value, unit, why in self._defaults.table():
            self._values[name] = value
            kind = Integer if isinstance(value, int) else Real
            self.register_variable(kind(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"{why} [{unit}]",
                getter=lambda n=name: self._values[n],
                setter=lambda v, n=name: self._values.__setitem__(n, v)))
            self._units[name] = unit if unit not in ("-", "flag") else ""
        self._plant: Plant | None = None
        self._sensor: PressureSensor | None = None
        self._trace = PlantTrace(1)
        self._k = 0

    def to_xml(self, model_options: dict[str, str] | None = None) -> Any:
        """The model description, with each variable's unit declared."""
        return complete(super().to_xml(model_options or {}), self._units)

    def params(self) -> PlantParams:
        """The parameter set from the values the master has set."""
        sections: dict[str, dict[str, Any]] = {}
        for name, default, _, _ in self._defaults.table():
            section, key = name.split(".", 1)
            value = self._values[name]
            sections.setdefault(section, {})[key] = (int(value) if isinstance(default, int)
                                                     else float(value))
        return self._defaults.replace(**sections)

    def exit_initialization_mode(self) -> None:
        # as ehb.plant.SensedPlant: the sensor's noise of tick k is its k-th draw
        params = self.params()
        self._plant = Plant(params)
        self._sensor = PressureSensor(params.sensor, self._plant.dt_s,
                                      np.random.default_rng(int(self.seed)))
        self._plant.reset(float(self.initial_pressure_mpa))
        self._k = 0
        self._sensor.sample(self._plant.pressure_mpa, 0)
        self.pressure_mpa = self.pressure_true_mpa = float(self.initial_pressure_mpa)
        self.motor_current_a = self.motor_speed_rad_s = 0.0

    def do_step(self, current_time: float, step_size: float) -> bool:
        plant, sensor, trace = self._plant, self._sensor, self._trace
        if plant is None or sensor is None:
            return False
        n = round(step_size / plant.dt_s)
        if n < 1 or not math.isclose(n * plant.dt_s, step_size, rel_tol=1e-9, abs_tol=1e-12):
            self.log(f"step size {step_size} s must be a whole number of plant ticks "
                     f"({plant.dt_s} s)")
            return False
        um = min(max(float(self.motor_pwm), 0.0), 1.0)
        uv = min(max(float(self.valve_pwm), 0.0), 1.0)
        for _ in range(n):
            plant.advance_into(um, uv, 1, trace, 0)
            self._k += 1
            self.pressure_mpa = sensor.sample(plant.pressure_mpa, self._k)
        self.pressure_true_mpa = plant.pressure_mpa
        self.motor_current_a = float(trace.motor_current_a[0])
        self.motor_speed_rad_s = float(trace.motor_speed_rad_s[0])
        return True
