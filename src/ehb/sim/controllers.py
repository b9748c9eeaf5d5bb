"""Controllers by CLI name, wired to the built-in plant's nominal input maps.

``pid``: motor PID and valve PI behind the split range (no dead zone);
``pid-dz``: the same behind the error dead zone of eq 40 (km = kv = 5 %).
"""

from __future__ import annotations

from collections.abc import Callable

from ehb.control.base import Controller
from ehb.control.pid import MotorPID, PIDSettings, ValvePI
from ehb.control.split import MotorValveController
from ehb.control.supervisor import NO_DEAD_ZONE, ErrorDeadZone
from ehb.params import PlantParams
from ehb.plant.nominal import motor_map, valve_map

MOTOR_DT_S = 0.01   # pressurising controller interval (NOTES.md §6)
VALVE_DT_S = 0.02   # depressurising controller interval, one valve PWM period

#: motor PID gains on MPa; tuned on the default plant for a fast 8 MPa step
#: with little overshoot (grid search over kp, ki, kd on the step and track runs)
MOTOR_PID = PIDSettings(kp=0.2, ki=0.5, kd=0.01, dt_s=MOTOR_DT_S)
#: valve PI gains on ln(MPa): the release loop d ln y/dt ~ -5.5 uv (eq 18)
VALVE_PI = PIDSettings(kp=2.0, ki=4.0, kd=0.0, dt_s=VALVE_DT_S)


def pid(params: PlantParams, dead_zone: bool = False) -> MotorValveController:
    """The baseline PID pair, optionally behind the eq-40 dead zone."""
    return MotorValveController(
        MotorPID(MOTOR_PID), ValvePI(VALVE_PI),
        ErrorDeadZone() if dead_zone else NO_DEAD_ZONE,
        motor_map(params), valve_map(params), name="pid-dz" if dead_zone else "pid",
    )


CONTROLLERS: dict[str, Callable[[PlantParams], Controller]] = {
    "pid": lambda p: pid(p, dead_zone=False),
    "pid-dz": lambda p: pid(p, dead_zone=True),
}


def make_controller(name: str, params: PlantParams, dead_zone: bool = False) -> Controller:
    """Build a controller by CLI name; ``dead_zone`` turns ``pid`` into ``pid-dz``."""
    if dead_zone and not name.endswith("-dz"):
        name = f"{name}-dz"
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name](params)
