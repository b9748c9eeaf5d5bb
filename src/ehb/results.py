"""The result of one closed-loop run, shared by the loop, the bench, metrics and plots.

``SimResult`` lives here, below ``sim``, ``rcp``, ``experiments`` and ``plot``, so
that each of them can hold a run without importing the loop that makes one.

Symbols: ``t`` time (s), ``pressure*`` wheel-cylinder pressure (MPa),
``motor_pwm``/``valve_pwm`` PWM duties in [0, 1], ``motor_speed`` rad/s,
``motor_current`` A, ``power_*`` W, ``hydraulic_work_j`` J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.pedal.chain import PedalSignals


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run, sampled at every plant tick (``t[k] = k*dt_s``).

    Pressures in MPa, PWM duties in [0, 1], speed rad/s, current A, power W.
    ``motor_pwm[k]``/``valve_pwm[k]`` are the commands applied from ``t[k]``.
    Pedal maneuvers add the pedal chain's signals, the brake-assist flag per
    tick and when it first fired.
    """

    t: np.ndarray
    pressure_ref: np.ndarray
    pressure: np.ndarray
    pressure_measured: np.ndarray
    motor_pwm: np.ndarray
    valve_pwm: np.ndarray
    motor_speed: np.ndarray
    motor_current: np.ndarray
    power_motor_w: np.ndarray
    power_valve_w: np.ndarray
    valve_position: np.ndarray
    hydraulic_work_j: float
    dt_s: float
    controller_dt_s: float
    maneuver: str
    controller: str
    pedal: PedalSignals | None = None
    brake_assist: np.ndarray | None = None
    ba_trigger_s: float | None = None

    @property
    def power_w(self) -> np.ndarray:
        """Total electrical power, motor and valve coil."""
        return self.power_motor_w + self.power_valve_w

    def to_columns(self) -> dict[str, np.ndarray]:
        """The time series as named columns (CSV header names with units)."""
        extra: dict[str, np.ndarray] = {}
        if self.pedal is not None:
            extra = {"pedal_travel_mm": self.pedal.travel_true_mm,
                     "pedal_travel_measured_mm": self.pedal.travel_raw_mm,
                     "pedal_travel_filtered_mm": self.pedal.travel_mm,
                     "pedal_speed_mm_s": self.pedal.speed_mm_s}
        if self.brake_assist is not None:
            extra["brake_assist"] = self.brake_assist
        base = {
            "t_s": self.t,
            "pressure_ref_mpa": self.pressure_ref,
            "pressure_mpa": self.pressure,
            "pressure_measured_mpa": self.pressure_measured,
            "motor_pwm": self.motor_pwm,
            "valve_pwm": self.valve_pwm,
            "motor_speed_rad_s": self.motor_speed,
            "motor_current_a": self.motor_current,
            "power_motor_w": self.power_motor_w,
            "power_valve_w": self.power_valve_w,
            "valve_position": self.valve_position,
        }
        return base | extra
