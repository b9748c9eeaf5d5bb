"""An ehb controller as an FMI 2.0 co-simulation slave (pythonfmu); ``ehb fmu export controller``.

This file is copied into the FMU and run by the FMU's host through pythonfmu,
so the host needs a Python with ehb installed (README, "FMI co-simulation").

Variables:

* inputs ``pressure_ref_mpa``, ``pressure_mpa`` (the measured pressure) and,
  for brake assist, ``pedal_travel_mm`` and ``pedal_speed_mm_s`` (the pedal
  chain's filtered travel and speed);
* outputs ``motor_pwm``, ``valve_pwm`` (duties in [0, 1]) and ``brake_assist``
  (1 while eq 24 fires);
* the controller's name, whether brake assist is on, and the plant parameters
  it was designed on are fixed at export (``ehb_controller.json`` and
  ``ehb_params.toml`` among the resources); exported with ``--models`` (and
  ``--design``) the GPC is built on that model file (``ehb_models.toml``) with
  that controller file's settings (``ehb_design.toml``).

The controller steps at its own interval ``dt_s`` (10 ms) whatever the master's
step: at each of its instants ``k dt_s`` inside a communication step
``[t, t + h)`` it computes a command from the inputs the master set at ``t``
and holds it; the outputs after the step are the last command. A master that
steps 1 ms, reads the plant, sets these inputs, steps this FMU and then feeds
its outputs to the plant for the same step runs the loop of ``ehb simulate``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from ehb.control.base import Controller, PedalInput
from ehb.fmi.description import complete
from ehb.params import PlantParams
from ehb.pedal.assist import BrakeAssist
from ehb.sim.controllers import make_controller

#: the controller's settings among the FMU's resources
CONFIG_FILE = "ehb_controller.json"
PARAMS_FILE = "ehb_params.toml"
#: with ``--models`` (and ``--design``): the model file and the controller file
MODELS_FILE = "ehb_models.toml"
DESIGN_FILE = "ehb_design.toml"
INPUTS = {"pressure_ref_mpa": ("MPa", "reference wheel pressure"),
          "pressure_mpa": ("MPa", "measured wheel pressure"),
          "pedal_travel_mm": ("mm", "filtered pedal travel (brake assist only)"),
          "pedal_speed_mm_s": ("mm/s", "filtered pedal speed (brake assist only)")}
OUTPUTS = {"motor_pwm": ("1", "motor PWM duty"), "valve_pwm": ("1", "valve PWM duty"),
           "brake_assist": ("1", "1 while brake assist (eq 24) fires")}


class EhbController(Fmi2Slave):
    """An ehb pressure controller (PID or GPC, optional brake assist) at its own 10 ms."""

    author = "ehb"
    description = ("ehb wheel-pressure controller (Xiong et al. 2018): reference and measured "
                   "pressure in, motor and valve PWM out, stepped at its own interval")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        res = Path(self.resources or ".")
        cfg = json.loads((res / CONFIG_FILE).read_text()) if (res / CONFIG_FILE).is_file() \
            else {"controller": "gpc-dz", "brake_assist": False}
        self.controller_name = str(cfg["controller"])
        self.with_brake_assist = bool(cfg["brake_assist"])
        self._params_file = res / PARAMS_FILE
        self._units: dict[str, str] = {}
        for name, (unit, text) in INPUTS.items():
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description=text))
            self._units[name] = unit
        for name, (unit, text) in OUTPUTS.items():
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.discrete,
                                        description=text))
            self._units[name] = unit
        self._ctrl: Controller | None = None
        self._next_k = 0

    def to_xml(self, model_options: dict[str, str] | None = None) -> Any:
        """The model description, with each variable's unit declared."""
        return complete(super().to_xml(model_options or {}), self._units)

    def exit_initialization_mode(self) -> None:
        params = (PlantParams.from_toml(self._params_file) if self._params_file.is_file()
                  else PlantParams())
        ctrl: Controller
        res = Path(self.resources or ".")
        if (res / MODELS_FILE).is_file():               # exported with --models [--design]
            from ehb.sim.model_file import controller_from_models, load_plant_models

            motor = valve = prediction = None
            if (res / DESIGN_FILE).is_file():
                from ehb.design.file import load_design

                d = load_design(res / DESIGN_FILE)
                motor, valve, prediction = d.motor, d.valve, d.prediction
            ctrl = controller_from_models(self.controller_name,
                                          load_plant_models(res / MODELS_FILE),
                                          motor_gpc=motor, valve_gpc=valve, prediction=prediction)
        else:
            ctrl = make_controller(self.controller_name, params)
        if self.with_brake_assist:
            ctrl = BrakeAssist(ctrl)
        ctrl.reset()
        self._ctrl = ctrl
        self._next_k = 0

    def do_step(self, current_time: float, step_size: float) -> bool:
        ctrl = self._ctrl
        if ctrl is None:
            return False
        dt = ctrl.dt_s
        end = current_time + step_size
        pedal = (PedalInput(float(self.pedal_travel_mm), float(self.pedal_speed_mm_s))
                 if self.with_brake_assist else None)
        # the controller's instants k dt in [t, t + h), counted in whole ticks
        while self._next_k * dt < end - 1e-9 * dt:
            t_k = self._next_k * dt
            cmd = ctrl.step(t_k, float(self.pressure_ref_mpa), float(self.pressure_mpa), pedal)
            self.motor_pwm, self.valve_pwm = float(cmd.motor_pwm), float(cmd.valve_pwm)
            self.brake_assist = 1.0 if cmd.brake_assist else 0.0
            self._next_k += 1
        return math.isfinite(self.motor_pwm) and math.isfinite(self.valve_pwm)
