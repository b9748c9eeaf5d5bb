"""The controller interface every controller of the library implements.

A controller is a small stateful object stepped by the loop every ``dt_s``
seconds with the time, the reference and the *measured* pressure, and returning
the two PWM commands. It never sees the plant's internals and reads no clock;
multi-rate parts inside it (the 50 Hz valve channel) count whole steps.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable


class PwmCommand(NamedTuple):
    """Applied PWM duties, each in [0, 1]."""

    motor_pwm: float
    valve_pwm: float


@runtime_checkable
class Controller(Protocol):
    """A pressure controller: ``reset()`` and ``step(...) -> PwmCommand``."""

    name: str
    dt_s: float

    def reset(self) -> None:
        """Forget all state, as at power-up."""

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> PwmCommand:
        """One control period: reference and measured pressure in, PWM out."""
        ...


@runtime_checkable
class ChannelController(Protocol):
    """One actuator's law: reference and measurement in, linearised input ``u`` out."""

    dt_s: float

    def reset(self) -> None:
        """Forget all state."""

    def step(self, pressure_ref_mpa: float, pressure_mpa: float, t_s: float = 0.0) -> float:
        """Linearised input ``u`` in [0, 1] for the period starting at ``t_s``."""
        ...
