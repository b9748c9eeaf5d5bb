"""The baseline PID channels: motor PID on pressure, valve PI on log pressure.

Symbols: ``e`` error, ``Kp``, ``Ki``, ``Kd`` gains, ``u`` linearised input in
[0, 1], ``Tf`` derivative filter time constant.

Habits from simple-pid: derivative on measurement (no kick on reference steps);
the integral is kept as the sum of ``Ki*e*dt`` so retuning gives no bump; anti
windup by conditional integration while the output is saturated.

The valve channel works on ``ln y`` because the release obeys
``d ln y/dt = -k uv`` (eq 38): a PI on the log error has the same loop gain at
every pressure (our choice; the paper does not say how its PID was built).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PIDSettings:
    """Gains and limits of one PID channel.

    Parameters
    ----------
    kp, ki, kd : float
        Proportional (1/unit), integral (1/(unit s)) and derivative (s/unit)
        gains, ``unit`` being MPa for the motor and ln(MPa) for the valve.
    dt_s : float
        Sample time of the channel.
    derivative_filter_s : float
        First-order filter on the derivative term, against sensor noise.
    """

    kp: float
    ki: float
    kd: float
    dt_s: float
    derivative_filter_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "derivative_filter_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"PID {name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ValueError(f"PID dt_s must be > 0 seconds, got {self.dt_s!r}")


class PID:
    """A PID law on (t, setpoint, measurement), output clamped to [0, 1].

    ``reverse=True`` makes the output rise when the measurement is above the
    setpoint (the release valve).
    """

    def __init__(self, settings: PIDSettings, reverse: bool = False) -> None:
        self.settings = settings
        self.dt_s = settings.dt_s
        self.sign = -1.0 if reverse else 1.0
        # derivative filter: d_f(k) = alpha*d_f(k-1) + (1-alpha)*d(k)
        self._alpha = settings.derivative_filter_s / (settings.derivative_filter_s + settings.dt_s)
        self.reset()

    def reset(self) -> None:
        """Zero the integral, forget the last measurement."""
        self.integral = 0.0
        self._last: float | None = None
        self._deriv = 0.0

    def step(self, t_s: float, setpoint: float, measurement: float) -> float:
        """One step of the law at ``t_s`` (unused: the law counts steps); ``u`` in [0, 1]."""
        s = self.settings
        e = self.sign * (setpoint - measurement)
        # derivative on measurement: -Kd*dy/dt (no kick on reference steps)
        if self._last is None:
            d = 0.0
        else:
            d = -self.sign * (measurement - self._last) / s.dt_s
        self._last = measurement
        self._deriv = self._alpha * self._deriv + (1.0 - self._alpha) * d
        p_d = s.kp * e + s.kd * self._deriv
        # integral as the sum of Ki*e*dt; conditional integration (anti-windup):
        # no integration while the output is saturated in the error's direction
        di = s.ki * e * s.dt_s
        u = p_d + self.integral + di
        if not ((u > 1.0 and di > 0.0) or (u < 0.0 and di < 0.0)):
            self.integral = min(max(self.integral + di, -1.0), 1.0)
        return min(max(p_d + self.integral, 0.0), 1.0)


class MotorPID:
    """Motor channel: PID on the pressure error (MPa) giving linearised ``um``."""

    def __init__(self, settings: PIDSettings) -> None:
        self.pid = PID(settings)
        self.dt_s = settings.dt_s

    def reset(self) -> None:
        self.pid.reset()

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> float:
        return self.pid.step(t_s, pressure_ref_mpa, pressure_mpa)


class ValvePI:
    """Valve channel: PI on ``ln(y) - ln(yr)`` giving linearised ``uv``.

    Pressures below ``floor_mpa`` are taken as the floor, so a zero reference
    opens the valve fully until the pressure is down to about the floor.
    """

    def __init__(self, settings: PIDSettings, floor_mpa: float = 0.05) -> None:
        if not floor_mpa > 0.0:
            raise ValueError(f"valve PI floor_mpa must be > 0, got {floor_mpa!r}")
        self.pid = PID(settings, reverse=True)
        self.dt_s = settings.dt_s
        self.floor_mpa = floor_mpa

    def reset(self) -> None:
        self.pid.reset()

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> float:
        f = self.floor_mpa
        return self.pid.step(t_s, math.log(max(pressure_ref_mpa, f)),
                             math.log(max(pressure_mpa, f)))
