"""The controller contract: what every controller of the library receives and returns.

A controller is a small stateful object that the loop (``ehb.sim.simulate``),
the bench (``ehb.rcp.ControllerNode``) and every other driver step the same
way, every ``dt_s`` seconds:

    cmd = controller.step(t_s, pressure_ref_mpa, pressure_mpa, pedal)

* ``t_s``: the time of this control period's start, in s (``k * dt_s``);
* ``pressure_ref_mpa``: the reference pressure, MPa;
* ``pressure_mpa``: the *measured* wheel pressure, MPa (the sensor's reading,
  never the plant's internal state);
* ``pedal``: on driver maneuvers, the pedal chain's filtered travel (mm) and
  speed (mm/s) as a :class:`PedalInput`; ``None`` when there is no pedal.
  A controller that has no use for it ignores it.

It returns a :class:`PwmCommand`: both duties in [0, 1], held until the next
step, and ``brake_assist`` (True while a brake-assist law overrides the
pressure tracking, else False). ``reset()`` forgets all state, as at power-up;
``name`` labels results. A controller reads no clock; multi-rate parts inside
it (the 50 Hz valve channel) count whole steps.

A channel law (:class:`ChannelController`: the motor PID, a GPC channel) has
the same argument order and returns one linearised input ``u`` in [0, 1].

Examples
--------
A controller written from scratch needs nothing from the library but the
command type:

>>> class Relay:
...     name, dt_s = "relay", 0.01
...     def reset(self) -> None:
...         pass
...     def step(self, t_s, pressure_ref_mpa, pressure_mpa, pedal=None):
...         e = pressure_ref_mpa - pressure_mpa
...         return PwmCommand(1.0 if e > 0.2 else 0.0, 1.0 if e < -0.2 else 0.0)
>>> isinstance(Relay(), Controller)
True
>>> Relay().step(0.0, 8.0, 0.0)
PwmCommand(motor_pwm=1.0, valve_pwm=0.0, brake_assist=False)
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol, runtime_checkable


def is_number(x: object) -> bool:
    """Whether ``x`` is a finite real number (not a bool): what a setting takes."""
    return (isinstance(x, (int, float)) and not isinstance(x, bool)
            and math.isfinite(float(x)))


class PwmCommand(NamedTuple):
    """Applied PWM duties, each in [0, 1]; whether brake assist produced them."""

    motor_pwm: float
    valve_pwm: float
    brake_assist: bool = False


class PedalInput(NamedTuple):
    """The pedal chain's filtered pedal travel (mm) and speed (mm/s) at a step."""

    travel_mm: float
    speed_mm_s: float


@runtime_checkable
class Controller(Protocol):
    """A pressure controller: ``reset()`` and ``step(...) -> PwmCommand`` (module notes)."""

    name: str
    dt_s: float

    def reset(self) -> None:
        """Forget all state, as at power-up."""

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        """One control period: reference, measured pressure (and pedal) in, PWM out."""
        ...


@runtime_checkable
class ChannelController(Protocol):
    """One actuator's law: same argument order, linearised input ``u`` out."""

    dt_s: float

    def reset(self) -> None:
        """Forget all state."""

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> float:
        """Linearised input ``u`` in [0, 1] for the period starting at ``t_s``."""
        ...
