"""Brake assist (eq 24): full motor power on a fast, deep pedal stroke.

    um = 1                 while d1 > 10 mm/s and dmc > 8 mm            (eq 24)
    um = pressure tracking otherwise

It wraps any controller of the library. Each step receives the pedal chain's
filtered travel and speed (the Levant differentiator's, as the ``pedal``
argument of the controller contract, ``ehb.control.base``); while it fires,
the motor runs at full PWM, the valve stays closed and the command says
``brake_assist=True``; when it stops, the wrapped controller is reset and
tracks from there. Without a pedal input it never fires.

``stop_at_reference`` (our addition, default on) also ends the assist once the
measured pressure reaches the driver's reference: the differentiator's speed
decays slowly after the pedal stops (its rate is limited by alpha), and eq 24
alone would keep the motor at full power well past the demanded pressure.
Once it has ended there it stays off for the rest of that stroke: it fires
again only after eq 24's condition has been false once (a new fast stroke),
so the still-high filtered speed cannot restart it as soon as the tracking
law lets the pressure dip below the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

from ehb.control.base import Controller, PedalInput, PwmCommand


@dataclass(frozen=True)
class AssistSettings:
    """Thresholds of eq 24."""

    speed_mm_s: float = 10.0
    travel_mm: float = 8.0
    stop_at_reference: bool = True

    def __post_init__(self) -> None:
        if not (self.speed_mm_s > 0 and self.travel_mm >= 0):
            raise ValueError("brake assist thresholds must be > 0 (speed) and >= 0 (travel)")


class BrakeAssist:
    """A controller that adds eq 24 to ``inner``."""

    def __init__(self, inner: Controller, settings: AssistSettings | None = None) -> None:
        self.inner = inner
        self.settings = settings if settings is not None else AssistSettings()
        self.name = f"{inner.name}+ba"
        self.dt_s = inner.dt_s
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self.active = False
        self._stroke_done = False   # ended at the reference during this fast stroke

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        s = self.settings
        # um = 1 while d1 > 10 mm/s and dmc > 8 mm   (eq 24)
        fire = (pedal is not None and pedal.speed_mm_s > s.speed_mm_s
                and pedal.travel_mm > s.travel_mm)
        if not fire:
            self._stroke_done = False
        elif self._stroke_done:
            fire = False
        elif s.stop_at_reference and pressure_mpa >= pressure_ref_mpa:
            fire = False
            self._stroke_done = True
        if fire:
            self.active = True
            return PwmCommand(1.0, 0.0, brake_assist=True)
        if self.active:
            self.active = False
            self.inner.reset()          # the wrapped law starts afresh from here
        return self.inner.step(t_s, pressure_ref_mpa, pressure_mpa, pedal)
