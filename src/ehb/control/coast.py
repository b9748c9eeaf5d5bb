"""Coast stop: end a pressure rise early, so that what is already in the line lands on target.

When the pump stops, the wheel pressure keeps rising: the flow already in the
brake tube arrives a dead time later, and the motor runs down against the
load. On units with long delays this coast is most of a small step (about
4 MPa after a stop at 1 MPa from full PWM on the slow units of the ``wide``
family; docs/model.md §28), so a controller that stops when the pressure
reaches the reference overshoots by that much.

:class:`CoastStop` predicts where the pressure would end if the motor stopped
now, from the identified pressurising model (eq 17, through its input map and
output map): the model's free response with zero input from this step on,
its highest value over ``horizon_s``,

    y_stop = y + kappa * (max_k y_free(k) - y),

where ``kappa`` (the *coast gain*, ``ehb.ident.coast``) corrects the model's
coast to the one measured on the bench record's own motor stops: a linear
ARX model holds neither the check valves that keep the pressure after the
stop nor the run-down's dependence on the load, and on the ``wide`` family
it predicts the coast 8-47 % too large.

``MotorValveController(coast_stop=...)`` applies it on an *approach*: the
reference steady (it moved less than ``steady_mpa`` over ``steady_s``) and
the rise started with an error of at least ``engage`` of the reference. When
``y_stop`` reaches ``(1 - aim) * yr`` the motor stops, the controller holds
and the motor channel is reset; the motor may start again only once the
pressure would end ``restart`` (a fraction of the reference) below it, its
coast included, or the reference moves, or the valve acts (eq 40); and a
coast that ended more than ``aim`` short is topped up by the channel once it
is over, even inside eq 40's band. One stop per reference: that top-up is
the channel's own. Ramps, sines and a slowly pressed pedal never engage it.

Symbols: ``y`` measured pressure, ``yr`` reference (MPa), ``z = g(y)`` the
output map's coordinate (``z = y`` without a map), ``u`` the linearised motor
input, ``A``, ``B``, ``d`` the model of eq 17.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap


@dataclass(frozen=True)
class CoastSettings:
    """When the coast stop acts (module notes); times in s, pressures in MPa.

    Parameters
    ----------
    aim : float
        The stop aims at ``(1 - aim) * yr``: a little short, since a coast
        that ends short is topped up while one that ends long is overshoot.
    engage : float
        Only rises that start with an error of at least this share of the
        reference are stopped early (a step, not a small correction).
    restart : float
        After a stop the motor may start again only when the pressure would
        end (its coast included) this share of the reference below it (a real
        deficit).
    horizon_s : float
        How far the free response is run to find its highest value.
    steady_s, steady_mpa : float
        The reference counts as steady when it moved less than
        ``max(steady_mpa, 0.01 yr)`` over the last ``steady_s``.
    """

    aim: float = 0.02
    engage: float = 0.1
    restart: float = 0.05
    horizon_s: float = 0.6
    steady_s: float = 0.1
    steady_mpa: float = 0.02

    def __post_init__(self) -> None:
        for name, lo, hi in (("aim", 0.0, 0.5), ("engage", 0.0, 1.0), ("restart", 0.0, 1.0),
                             ("horizon_s", 0.01, 10.0), ("steady_s", 0.0, 10.0),
                             ("steady_mpa", 0.0, 10.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"coast stop {name} must lie in [{lo}, {hi}], got {value!r}")


def free_response_peak(a: Sequence[float], b: Sequence[float], delay: int,
                       z_past: Sequence[float], u_past: Sequence[float], n: int) -> float:
    """Highest value of ``A(q) z(k) = B(q) u(k-1-d)`` over the next ``n`` steps with
    ``u = 0`` from now on: ``z_past`` ends with the present output ``z(j)``,
    ``u_past`` with the input of the step just taken, ``u(j-1)`` (oldest first);
    the present ``z(j)`` if the response never rises above it."""
    na, nb = len(a), len(b)
    z = list(z_past[-na:])
    u = list(u_past[-(nb + delay):]) if nb + delay > 0 else []
    u = [0.0] * (nb + delay - len(u)) + u
    best = z[-1]
    for _ in range(n):
        u.append(0.0)                   # u(k-1) = 0 for the step k computed next
        # z(k) = -a1 z(k-1) - ... + b1 u(k-1-d) + b2 u(k-2-d) + ...   (eq 17)
        zk = 0.0
        for i in range(na):
            zk -= a[i] * z[-1 - i]
        for m in range(nb):
            zk += b[m] * u[-1 - delay - m]
        z.append(zk)
        if zk > best:
            best = zk
    return best


class CoastStop:
    """The pressure a stop now would end at, and when to stop (module notes).

    Parameters
    ----------
    model : ARXModel
        The pressurising model (eq 17), in ``z`` when ``output_map`` is given.
    motor_map : InputMap
        Its Hammerstein input map ``u = f(v)``.
    gain : float
        The coast gain ``kappa`` (``ehb.ident.coast.coast_gain``), > 0.
    output_map : OutputMap, optional
        The stage's Wiener output map (``None``: linear in the pressure).
    settings : CoastSettings
        When it acts.
    """

    def __init__(self, model: ARXModel, motor_map: InputMap, gain: float,
                 output_map: OutputMap | None = None,
                 settings: CoastSettings | None = None) -> None:
        if not (math.isfinite(gain) and 0.0 < gain <= 3.0):
            raise ValueError(f"coast gain must lie in (0, 3], got {gain!r}")
        self.model = model
        self.motor_map = motor_map
        self.gain = float(gain)
        self.output_map = output_map
        self.settings = settings if settings is not None else CoastSettings()
        self.dt_s = model.ts_s
        self._a = [float(x) for x in model.a]
        self._b = [float(x) for x in model.b]
        self._n = max(1, round(self.settings.horizon_s / self.dt_s))
        self._steady_n = max(1, round(self.settings.steady_s / self.dt_s))
        self.reset()

    def reset(self) -> None:
        """Forget the past, as at power-up (motor at rest, no pressure)."""
        na, nb, d = len(self._a), len(self._b), self.model.delay_samples
        self._z: deque[float] = deque([0.0] * max(na, 1), maxlen=max(na, 1))
        self._u: deque[float] = deque([0.0] * max(nb + d, 1), maxlen=max(nb + d, 1))
        self._refs: deque[float] = deque(maxlen=self._steady_n + 1)
        self.stopped = False        # the motor is held off after a stop
        self._e0 = 0.0              # the error the present rise started with
        self._was_on = False
        self._stopped_at = math.nan  # the reference of the last stop

    def observe(self, pressure_mpa: float, pressure_ref_mpa: float) -> None:
        """This step's measured pressure and reference (before deciding)."""
        y = pressure_mpa
        z = y if self.output_map is None else float(self.output_map(np.array([y]))[0])
        self._z.append(z)
        self._refs.append(pressure_ref_mpa)

    def applied(self, motor_pwm: float) -> None:
        """The motor PWM applied this step (after the decision)."""
        self._u.append(float(self.motor_map(motor_pwm)))
        self._was_on = motor_pwm > 0.0

    def end_pressure_mpa(self) -> float:
        """Where the pressure would end if the motor stopped now: ``y_stop`` (MPa)."""
        peak_z = free_response_peak(self._a, self._b, self.model.delay_samples,
                                    list(self._z), list(self._u), self._n)
        peak = peak_z if self.output_map is None else float(
            self.output_map.inverse(np.array([peak_z]))[0])
        y = self._z[-1] if self.output_map is None else float(
            self.output_map.inverse(np.array([self._z[-1]]))[0])
        return y + self.gain * (peak - y)

    def _steady(self, ref: float) -> bool:
        if len(self._refs) <= self._steady_n:
            return False
        moved = max(self._refs) - min(self._refs)
        return moved < max(self.settings.steady_mpa, 0.01 * ref)

    def holds_motor(self, pressure_ref_mpa: float, pressure_mpa: float,
                    valve_active: bool) -> bool:
        """Whether the motor must stay off this step although the channel would run it.

        Call on the steps where the supervisor asks for the motor, after
        :meth:`observe`.
        """
        s = self.settings
        ref, y = pressure_ref_mpa, pressure_mpa
        if self.stopped:
            # start again on a real deficit: where the pressure now ends, the coast
            # included, lies `restart` below the reference
            if (valve_active or not self._steady(ref)
                    or self.end_pressure_mpa() < (1.0 - s.restart) * ref):
                self.stopped = False
                self._e0 = ref - y
            else:
                return True
        if not self._was_on:
            self._e0 = ref - y                 # a rise starts here
        if self._e0 < s.engage * ref or not self._steady(ref):
            return False
        if abs(ref - self._stopped_at) < max(s.steady_mpa, 0.01 * ref):
            return False                       # one stop per reference: the rest is the channel's
        if self.end_pressure_mpa() >= (1.0 - s.aim) * ref:
            self.stopped = True
            self._stopped_at = ref
            return True
        return False

    def released(self, valve_active: bool) -> None:
        """A step where the supervisor did not ask for the motor."""
        if valve_active:
            self.stopped = False

    def tops_up(self, pressure_ref_mpa: float, pressure_mpa: float) -> bool:
        """Whether to start the motor although the supervisor holds: after a stop,
        once the coast is over and it ended more than ``aim`` short (inside eq 40's
        band, where the supervisor would leave it)."""
        if not self.stopped or not self._steady(pressure_ref_mpa):
            return False
        end = self.end_pressure_mpa()
        s = self.settings
        if end - pressure_mpa < 0.005 * pressure_ref_mpa and end < (1.0 - s.aim) * pressure_ref_mpa:
            self.stopped = False
            self._e0 = pressure_ref_mpa - pressure_mpa
            return True
        return False
