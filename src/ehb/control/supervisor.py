"""The error dead-zone supervisor (eq 40): which actuator may act.

    u = [um, 0]'  if e >  km * yr     (pressure too low: motor)
    u = [0, uv]'  if e < -kv * yr     (pressure too high: valve)
    u = [0, 0]'   otherwise           (hold)

with ``e = yr - y``. ``km = kv = 0`` is the plain split range of the paper's
"without dead zone" runs: motor when the pressure is low, valve when high,
never both. ``floor_mpa`` widens the band to at least that many MPa (default 0:
eq 40 as printed); it keeps sensor noise from toggling the actuators near a
zero reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HOLD = 0
MOTOR = 1
VALVE = -1


@dataclass(frozen=True)
class ErrorDeadZone:
    """Eq 40 with relative bands ``km``, ``kv`` (fractions of the reference).

    ``latch_motor=True`` adds memory: a motor that started stays on until the
    error reaches zero (the pressure meets the reference) instead of stopping
    as soon as the error is back inside the band. On a ramp the motor then runs
    through instead of stopping and restarting every few percent;
    ``latch_valve`` does the same for the valve (our options; eq 40 as printed
    is both False). Pass the previous mode to ``mode``.

    ``confirm = n > 1`` (our option; eq 40: 1) lets a *marginal* start (an
    error below twice the band) through only when it is asked for on n
    consecutive steps, so one noisy sample cannot start an actuator; a large
    error acts at once. ``MotorValveController`` applies it (it keeps the count).
    """

    km: float = 0.05
    kv: float = 0.05
    floor_mpa: float = 0.0
    latch_motor: bool = False
    latch_valve: bool = False
    confirm: int = 1

    def __post_init__(self) -> None:
        for name in ("km", "kv"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 0.5):
                raise ValueError(f"dead zone {name} must lie in [0, 0.5] (the paper: at most "
                                 f"0.05), got {value!r}")
        if not (math.isfinite(self.floor_mpa) and self.floor_mpa >= 0.0):
            raise ValueError(f"dead zone floor_mpa must be >= 0, got {self.floor_mpa!r}")
        if int(self.confirm) != self.confirm or not 1 <= self.confirm <= 10:
            raise ValueError(f"dead zone confirm must be 1..10 steps, got {self.confirm!r}")

    def marginal(self, pressure_ref_mpa: float, pressure_mpa: float) -> bool:
        """Whether the error is below twice the band it crossed."""
        e = abs(pressure_ref_mpa - pressure_mpa)
        k = self.km if pressure_ref_mpa >= pressure_mpa else self.kv
        return e < 2.0 * max(k * pressure_ref_mpa, self.floor_mpa)

    def mode(self, pressure_ref_mpa: float, pressure_mpa: float, previous: int = HOLD) -> int:
        """``MOTOR``, ``VALVE`` or ``HOLD`` for this reference and measurement."""
        e = pressure_ref_mpa - pressure_mpa
        if e > max(self.km * pressure_ref_mpa, self.floor_mpa):
            return MOTOR
        if e < -max(self.kv * pressure_ref_mpa, self.floor_mpa):
            return VALVE
        if previous == MOTOR and self.latch_motor and e > 0.0:
            return MOTOR
        if previous == VALVE and self.latch_valve and e < 0.0:
            return VALVE
        return HOLD


#: the split range without a dead zone
NO_DEAD_ZONE = ErrorDeadZone(km=0.0, kv=0.0)
