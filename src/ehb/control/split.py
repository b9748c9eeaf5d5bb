"""Motor and valve channels behind the supervisor: the paper's block diagram.

    yr, y -> supervisor (eq 40) -> motor channel (10 ms) -> f_m^-1 -> motor PWM
                                -> valve channel (20 ms) -> f_v^-1 -> valve PWM

The channel laws (PID, GPC) compute linearised inputs ``u``; the applied PWM is
``v = f^-1(u)`` through the Hammerstein maps (eq 9). The valve channel runs
every ``valve_every`` steps, counted in whole steps; between its steps the valve
command is held. An inactive channel is reset and outputs zero.
"""

from __future__ import annotations

import math

from ehb.control.base import ChannelController, PedalInput, PwmCommand
from ehb.control.coast import CoastStop
from ehb.control.gpc import GPC
from ehb.control.prediction import PredictionSettings, ReferenceRate
from ehb.control.supervisor import HOLD, MOTOR, VALVE, ErrorDeadZone
from ehb.maps import InputMap
from ehb.ticks import whole_multiple

#: the largest sensor zero error a controller takes (MPa): more is pressure in the
#: wheels, not a zero error (``ehb.ident.zero``)
MAX_ZERO_MPA = 0.3


class MotorValveController:
    """A two-actuator pressure controller from two channel laws and eq 40.

    Parameters
    ----------
    motor, valve : ChannelController
        The motor law (stepped every ``motor.dt_s``) and the valve law (every
        ``valve.dt_s``, a whole multiple of the motor's).
    supervisor : ErrorDeadZone
        Which actuator may act (eq 40); ``NO_DEAD_ZONE`` for the split range.
    motor_map, valve_map : InputMap
        Hammerstein maps ``u = f(v)``; the PWM applied is ``f^-1(u)``.
    name : str
        Name for results and reports.
    motor_idle_at_dead_zone : bool
        While the motor channel is active and asks for ``u = 0``, apply the PWM
        where the map's rising part extrapolates to zero (``running_zero``)
        instead of 0: a running motor then slows as the channel's linear model
        predicts (``u = 0`` is where the drive just balances friction), a
        stopped one stays stopped. When the supervisor holds, the motor is off
        (PWM 0) either way.
    prediction : PredictionSettings, optional
        Predict the reference from its own rate (``ehb.control.prediction``):
        the supervisor judges the error against it ``lead_s`` ahead, and
        channels with a ``reference_rate`` (the GPC) predict it as a ramp over
        their horizon. ``None``: the reference as given.
    coast_stop : CoastStop, optional
        End a step's rise early (``ehb.control.coast``).
    sensor_zero_mpa : float
        Subtracted from every reading before anything else sees it: the
        pressure sensor's zero error (``ehb.ident.zero``, docs/model.md §29).

    With ``prediction`` and a motor GPC in its tracking mode
    (``GPCSettings.track_ramp_steps``), a running motor is not stopped by eq
    40's hold while the reference rises faster than the channel's
    ``track_rate_mpa_s``: the motor latch already keeps it on below the (led)
    reference, so this keeps the channel's own input on while the pressure is
    above it by less than the valve band, and a reference that rises on does
    not stop and restart the motor every few steps.
    """

    def __init__(self, motor: ChannelController, valve: ChannelController,
                 supervisor: ErrorDeadZone, motor_map: InputMap, valve_map: InputMap,
                 name: str = "controller", motor_idle_at_dead_zone: bool = False,
                 prediction: PredictionSettings | None = None,
                 coast_stop: CoastStop | None = None, sensor_zero_mpa: float = 0.0) -> None:
        self.motor = motor
        self.valve = valve
        self.supervisor = supervisor
        self.motor_map = motor_map
        self.valve_map = valve_map
        self.name = name
        self.motor_idle_at_dead_zone = motor_idle_at_dead_zone
        self._v_idle = motor_map.running_zero if motor_idle_at_dead_zone else 0.0
        self.dt_s = motor.dt_s
        self.valve_every = whole_multiple(valve.dt_s, motor.dt_s, "valve channel period")
        self.prediction = prediction
        self.coast_stop = coast_stop
        if not (math.isfinite(sensor_zero_mpa) and abs(sensor_zero_mpa) <= MAX_ZERO_MPA):
            raise ValueError(f"sensor zero must lie in [-{MAX_ZERO_MPA}, {MAX_ZERO_MPA}] MPa, "
                             f"got {sensor_zero_mpa!r}")
        self.sensor_zero_mpa = float(sensor_zero_mpa)
        if coast_stop is not None and coast_stop.dt_s != motor.dt_s:
            raise ValueError(f"the coast stop's model runs every {coast_stop.dt_s} s, the "
                             f"motor channel every {motor.dt_s} s: they must match")
        if (coast_stop is not None and supervisor.km > 0.0 and not supervisor.latch_motor):
            raise ValueError("the coast stop tops up a coast that ended short by starting the "
                             "motor once; a dead zone without latch_motor would stop it again "
                             "after one step: use latch_motor=True (as gpc-dz) or no dead zone")
        self._rate = ReferenceRate(prediction, motor.dt_s) if prediction is not None else None
        ms = motor.settings if isinstance(motor, GPC) else None
        #: the rate above which a running motor rides through eq 40's hold (None: never)
        self.track_rate_mpa_s: float | None = (
            ms.track_rate_mpa_s if prediction is not None and ms is not None
            and ms.track_ramp_steps else None)
        # the channels that take the reference's rate (the GPC), found once
        self._rate_channels = tuple(ch for ch in (motor, valve) if hasattr(ch, "reference_rate"))
        if prediction is not None:
            for ch in self._rate_channels:
                ch.set_rate_horizon(prediction.horizon_s)  # type: ignore[attr-defined]
        self.reset()

    def reset(self) -> None:
        self.motor.reset()
        self.valve.reset()
        self._k = 0
        self._uv = 0.0
        self.mode = 0
        self._asks = 0
        self._asked = HOLD
        self._rising = False
        self._bled = False
        self._valve_k = -(1 << 30)      # the control step of the valve channel's last step
        if self._rate is not None:
            self._rate.reset()
        if self.coast_stop is not None:
            self.coast_stop.reset()

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        """One motor period (the pedal is not used: pressure tracking only)."""
        pressure_mpa = pressure_mpa - self.sensor_zero_mpa
        ref_dz = pressure_ref_mpa
        if self._rate is not None:
            # the supervisor judges the error against the reference lead_s ahead; the
            # channels predict it over their horizon from its rate
            rate = self._rate.update(pressure_ref_mpa)
            ref_dz = self._rate.lead(pressure_ref_mpa)
            for ch in self._rate_channels:
                ch.reference_rate = rate
        # eq 40 remembers its own decision: a bleed's valve (below) is the coast stop's
        before = HOLD if self._bled else self.mode
        mode = self.supervisor.mode(ref_dz, pressure_mpa, before)
        if (mode == HOLD and before == MOTOR and self._rate is not None
                and self.track_rate_mpa_s is not None
                and self._rate.rate > self.track_rate_mpa_s):
            mode = MOTOR                        # the tracking mode rides through the hold
        sup = self.supervisor
        if mode != before and mode != HOLD and sup.confirm > 1:
            # a marginal start must be asked for on `confirm` steps in a row
            self._asks = self._asks + 1 if mode == self._asked else 1
            self._asked = mode
            if self._asks < sup.confirm and sup.marginal(ref_dz, pressure_mpa):
                mode = before if before != MOTOR and before != VALVE else HOLD
        else:
            self._asks, self._asked = 0, HOLD
        cs = self.coast_stop
        if cs is not None:
            cs.observe(pressure_mpa, pressure_ref_mpa)
            if mode == MOTOR and cs.holds_motor(pressure_ref_mpa, pressure_mpa):
                mode = HOLD                     # the coast carries it the rest of the way
            elif mode == HOLD and cs.tops_up(pressure_ref_mpa, pressure_mpa):
                mode = MOTOR                    # the coast ended short: the channel finishes
            elif mode == VALVE:
                cs.released()
        bleed = cs.bleed_pressure(pressure_ref_mpa) if cs is not None and mode == HOLD else None
        if bleed is not None:
            mode = VALVE                        # the coast would carry it past: bleed
        u_rise = cs.rise_input(pressure_ref_mpa) if cs is not None and mode == MOTOR else None
        if u_rise is not None:
            if not self._rising:
                self.motor.reset()              # the channel takes over afresh after it
            um = u_rise                         # the stop's full-power rise
        elif mode == MOTOR:
            um = self.motor.step(t_s, pressure_ref_mpa, pressure_mpa)
        else:
            if self.mode == MOTOR:
                self.motor.reset()
            um = 0.0
        if mode == VALVE:
            # the valve channel steps on its grid, every valve_every steps; a bleed
            # starts at once, and the channel then waits its whole period again
            due = (self._k % self.valve_every == 0
                   and self._k - self._valve_k >= self.valve_every)
            if due or (bleed is not None and self.mode != VALVE):
                self._uv = self.valve.step(t_s, pressure_ref_mpa,
                                           pressure_mpa if bleed is None else bleed)
                self._valve_k = self._k
        else:
            if self.mode == VALVE:
                self.valve.reset()
            self._uv = 0.0
        self.mode = mode
        self._bled = bleed is not None
        self._rising = u_rise is not None
        self._k += 1
        vm = self.motor_map.inverse_scalar(um)
        if mode == MOTOR and um <= 0.0:
            vm = self._v_idle
        if cs is not None:
            cs.applied(vm)
        return PwmCommand(vm, self.valve_map.inverse_scalar(self._uv))
