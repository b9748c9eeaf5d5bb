"""The relay baseline: full power or nothing, the physical bound of a variant.

    e = yr - y
    e > band        -> motor PWM 1, valve PWM 0   (pressurise at full power)
    e < -band       -> motor PWM 0, valve PWM 1   (release at full power)
    |e| <= band     -> both off                   (hold)

It is the crudest controller that can track at all, and the fastest: at full
motor PWM it rises as fast as the plant can (``ehb.sim.limits.time_optimal_t90``),
so on a plant family it shows what each variant can physically reach. It
chatters: every crossing of the band is an actuator start.

Symbols: ``yr`` reference pressure (MPa), ``y`` measured pressure (MPa),
``e`` tracking error (MPa), ``band`` the half-width of the hold band (MPa).
"""

from __future__ import annotations

from dataclasses import dataclass

from ehb.control.base import PedalInput, PwmCommand, is_number

#: the hold band's half-width of the family benchmark (issue 12: ref -+ 0.2 MPa)
RELAY_BAND_MPA = 0.2
#: the relay steps at the motor channel's interval, like every controller by name
RELAY_DT_S = 0.01


@dataclass(frozen=True)
class RelaySettings:
    """The relay's settings.

    Parameters
    ----------
    band_mpa : float
        Half-width of the hold band around the reference (MPa, >= 0): the motor
        runs below ``yr - band_mpa``, the valve opens above ``yr + band_mpa``.
    dt_s : float
        Control interval (s, > 0); a whole multiple of the plant tick.
    """

    band_mpa: float = RELAY_BAND_MPA
    dt_s: float = RELAY_DT_S

    def __post_init__(self) -> None:
        if not (is_number(self.band_mpa) and self.band_mpa >= 0.0):
            raise ValueError(f"relay band_mpa must be a finite pressure >= 0 MPa, "
                             f"got {self.band_mpa!r}")
        if not (is_number(self.dt_s) and self.dt_s > 0.0):
            raise ValueError(f"relay dt_s must be a finite interval > 0 s, got {self.dt_s!r}")


class Relay:
    """Full motor PWM below ``yr - band``, full valve PWM above ``yr + band``, else off.

    A :class:`~ehb.control.base.Controller` without state: the command depends
    on this step's reference and measurement only.

    Parameters
    ----------
    settings : RelaySettings, optional
        Band and interval (default: 0.2 MPa at 10 ms).
    name : str
        Name for results and reports.

    Examples
    --------
    >>> relay = Relay()
    >>> relay.step(0.0, 8.0, 7.7)
    PwmCommand(motor_pwm=1.0, valve_pwm=0.0, brake_assist=False)
    >>> relay.step(0.0, 8.0, 7.9)
    PwmCommand(motor_pwm=0.0, valve_pwm=0.0, brake_assist=False)
    >>> relay.step(0.0, 8.0, 8.3)
    PwmCommand(motor_pwm=0.0, valve_pwm=1.0, brake_assist=False)
    """

    def __init__(self, settings: RelaySettings | None = None, name: str = "relay") -> None:
        self.settings = settings if settings is not None else RelaySettings()
        self.name = name
        self.dt_s = self.settings.dt_s

    def reset(self) -> None:
        """Nothing to forget: the relay has no state."""

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        """Full motor, full valve or both off, from this step's error alone."""
        # e = yr - y
        e = pressure_ref_mpa - pressure_mpa
        band = self.settings.band_mpa
        if e > band:
            return PwmCommand(1.0, 0.0)
        if e < -band:
            return PwmCommand(0.0, 1.0)
        return PwmCommand(0.0, 0.0)
