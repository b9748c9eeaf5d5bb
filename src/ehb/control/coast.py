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
its highest value over ``HORIZON_S`` (0.6 s),

    y_stop = y + kappa * (max_k y_free(k) - y),

where ``kappa`` (the *coast gain*, ``ehb.ident.coast``) corrects the model's
coast to the one measured on the bench record's own motor stops: a linear
ARX model holds neither the check valves that keep the pressure after the
stop nor the run-down's dependence on the load, and on the ``wide`` family
it predicts the coast 8-47 % too large.
With a schedule (a record with the bench plan's coast runs), the full rise
takes ``kappa`` from it at the model's predicted end ``max_k y_free(k)``
(:meth:`CoastStop.gain_at`): after a short run from rest the model's coast is
several times too large, and one gain measured at 8 MPa stops cannot hold
both ends.

``MotorValveController(coast_stop=...)`` applies it on an *approach*: the
reference steady (it moved less than ``steady_mpa`` over ``steady_s``, or
since its step) and the rise started with an error of at least ``engage`` of
the reference. When ``y_stop`` reaches ``(1 - aim) * yr`` the motor stops,
the controller holds and the motor channel is reset. The motor stays off
until the coast is over (the model's dead time has passed and the predicted
end is reached), or the reference moves, or the valve acts (eq 40); a coast
that ended more than ``aim`` short is then topped up by the channel, even
inside eq 40's band. One stop per step (two with the full rise's second
rise, below): the top-up is the channel's own.
Ramps, sines and a slowly pressed pedal never engage it.

With ``full_rise`` the approach runs the motor at full PWM instead of the
channel's command (:meth:`CoastStop.rise_input`): for an input bounded to
[0, 1] that can only push the pressure up, full input until one switch is the
time-optimal rise. The last step before the stop gets the share of a full
step that puts the predicted end on the aim, interpolated between "stop now"
and "one more full step". In the model's coordinate ``z`` the free response is
linear in this step's input and its peak, the highest of such responses, is
convex in it, so with one coast gain the interpolation errs short, never long
(in the pressure as well where the output map's inverse is convex, as a
stiffening caliper's). With a schedule the gain moves with the peak, and the
share can land a few kPa past the aim (docs/model.md §28).
Within a tenth of the aim below it (``LANDED``) the rise has landed and stops.
A coast predicted to end short by more than ``engage`` (once the model's dead
time has passed since the stop) gets one more full rise at once, with its own
stop, before the channel's top-up: the channel, starting a motor at rest
against the pressure, would take longer than the first rise did.

While the motor is off after a stop, a coast predicted (from the readings so
far) to end more than ``bleed`` (6 %) past the reference is bled off: the
valve channel acts on that predicted end instead of the reading
(:meth:`CoastStop.bleed_pressure`), starting at once rather than on its 20 ms
grid, for as long as the prediction stays past the threshold.

Symbols: ``y`` measured pressure, ``yr`` reference (MPa), ``z = g(y)`` the
output map's coordinate (``z = y`` without a map), ``u`` the linearised motor
input, ``A``, ``B``, ``d`` the model of eq 17.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap, output_y

#: how far ahead the free response is run to find its highest value (s); the coast
#: gain is measured with the same horizon (``ehb.ident.coast``)
HORIZON_S = 0.6
#: the coast gain's range: above it the model does not hold the coast at all
MAX_GAIN = 3.0
#: a full rise has landed when its predicted end is within this share of the aim below it
LANDED = 0.1


@dataclass(frozen=True)
class CoastSettings:
    """When the coast stop acts (module notes); times in s, pressures in MPa.

    Parameters
    ----------
    aim : float
        The stop aims at ``(1 - aim) * yr``: a little short, since a coast
        that ends short is topped up while one that ends long is overshoot;
        a coast that ends more than ``aim`` short is topped up.
    engage : float
        Only rises that start with an error of at least this share of the
        reference are stopped early (a step, not a small correction); more
        than ``aim``.
    step_mpa : float
        A step: the reference jumps by at least this and ``engage`` of itself
        in one control step (a 40 MPa/s ramp moves 0.4 MPa in 10 ms).
    steady_s, steady_mpa : float
        The reference counts as steady when it moved less than
        ``max(steady_mpa, 0.01 yr)`` over the last ``steady_s``, or since its
        last step if that is more recent; references up to ``steady_mpa`` are
        never stopped for.
    full_rise : bool
        Run the motor at full PWM until the stop (the time-optimal rise of a
        one-sided input), its last step shortened so that the predicted coast
        ends on the aim; ``False``: the motor channel drives the rise.
    bleed : float
        During a coast, the valve bleeds off what the coast is predicted to
        carry more than this share past the reference (1: never).
    adapt : float
        With ``full_rise``: when a step's first coast is predicted to end more
        than ``engage`` short, its second full rise scales the coast gain by
        what the first coast showed, the pressure it is now predicted to end at
        over the one predicted at the stop (above the pressure at the stop),
        down to ``1 - adapt`` of the identified gain; never up. The gain is
        measured on the bench record's long rises; after a short one from rest
        the model over-predicts the coast (docs/model.md §28). 0: as
        identified. Back to the identified gain at the next reference.
    """

    aim: float = 0.02
    engage: float = 0.1
    step_mpa: float = 0.5
    steady_s: float = 0.1
    steady_mpa: float = 0.02
    full_rise: bool = False
    bleed: float = 0.06
    adapt: float = 0.2

    def __post_init__(self) -> None:
        for name, lo, hi in (("aim", 0.0, 0.5), ("engage", 0.0, 1.0), ("step_mpa", 0.0, 50.0),
                             ("steady_s", 0.0, 10.0), ("steady_mpa", 0.0, 10.0),
                             ("bleed", 0.0, 1.0), ("adapt", 0.0, 0.9)):
            value = getattr(self, name)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"coast stop {name} must lie in [{lo}, {hi}], got {value!r}")
        if not self.engage > self.aim:
            raise ValueError(f"coast stop engage ({self.engage!r}) must be more than aim "
                             f"({self.aim!r}): a rise that starts inside the aim would be "
                             "stopped at once")


def schedule_problem(ends: Sequence[float], gains: Sequence[float]) -> tuple[str, str] | None:
    """What is wrong with ``ends``/``gains`` as a coast gain schedule, as ``(part,
    why)`` with ``part`` ``"ends"`` or ``"gains"``; ``None`` for a schedule (at least
    two knots, the ends positive and increasing in MPa, the gains in (0,
    ``MAX_GAIN``]) or for both empty."""
    if not ends and not gains:
        return None
    if not all(math.isfinite(e) and e > 0.0 for e in ends) or any(
            b <= a for a, b in zip(ends[:-1], ends[1:], strict=True)):
        return "ends", f"the schedule's ends must be positive and increasing, got {tuple(ends)!r}"
    if len(ends) != len(gains) or len(ends) < 2:
        return "gains", (f"a coast gain schedule needs as many gains as ends, at least two: "
                         f"got {len(ends)} ends and {len(gains)} gains")
    if not all(math.isfinite(g) and 0.0 < g <= MAX_GAIN for g in gains):
        return "gains", (f"the schedule's gains must lie in (0, {MAX_GAIN:g}], got "
                         f"{tuple(gains)!r}")
    return None


def check_schedule(ends: Sequence[float], gains: Sequence[float]) -> None:
    """Raise ``ValueError`` unless ``ends``/``gains`` is a coast gain schedule (or both
    are empty; :func:`schedule_problem`)."""
    problem = schedule_problem(ends, gains)
    if problem is not None:
        raise ValueError(problem[1])


def free_response_peak(a: Sequence[float], b: Sequence[float], delay: int,
                       z_past: Iterable[float], u_past: Iterable[float], n: int,
                       u_now: float = 0.0) -> float:
    """Highest value of ``A(q) z(k) = B(q) u(k-1-d)`` over the next ``n`` steps with
    ``u(j) = u_now`` and ``u = 0`` after it: ``z_past`` ends with the present output
    ``z(j)``, ``u_past`` with the input of the step just taken, ``u(j-1)`` (oldest
    first); the present ``z(j)`` if the response never rises above it."""
    na, nb = len(a), len(b)
    z = list(z_past)[-na:]
    u = list(u_past)[-(nb + delay):] if nb + delay > 0 else []
    u = [0.0] * (nb + delay - len(u)) + u
    best = z[-1]
    for k in range(n):
        u.append(u_now if k == 0 else 0.0)  # u(k-1) for the step k computed next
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


def peak_pressure_mpa(a: Sequence[float], b: Sequence[float], delay: int,
                      output_map: OutputMap | None, z_past: Iterable[float],
                      u_past: Iterable[float], n: int, u_now: float = 0.0) -> float:
    """:func:`free_response_peak` in the pressure: through ``g^-1`` of the output map
    (``None``: the model is linear in the pressure)."""
    peak_z = free_response_peak(a, b, delay, z_past, u_past, n, u_now)
    g = output_map
    return peak_z if g is None else output_y(g.a, g.psi_mpa, peak_z)


class CoastStop:
    """The pressure a stop now would end at, and when to stop (module notes).

    Parameters
    ----------
    model : ARXModel
        The pressurising model (eq 17), in ``z`` when ``output_map`` is given.
    motor_map : InputMap
        Its Hammerstein input map ``u = f(v)``.
    gain : float
        The coast gain ``kappa`` (``ehb.ident.coast.coast_gain``), in (0, 3].
    output_map : OutputMap, optional
        The stage's Wiener output map (``None``: linear in the pressure).
    settings : CoastSettings
        When it acts.
    schedule : (ends, gains), optional
        The coast gain scheduled on the model's predicted end
        (``ehb.ident.coast``: knots in MPa, increasing, and the gain at each).
        The full rise uses it (:meth:`gain_at`), since it is measured on stops
        of full PWM from rest; the channel's rise keeps ``gain``. ``None``: the
        one gain everywhere.

    Each control step: :meth:`observe` the reading and the reference, then
    :meth:`holds_motor` (the supervisor asks for the motor) or
    :meth:`tops_up` (it holds) or :meth:`released` (the valve acts); then
    :meth:`bleed_pressure` where the controller still holds, or
    :meth:`rise_input` where the motor runs; then :meth:`applied` with the motor
    PWM applied.
    """

    def __init__(self, model: ARXModel, motor_map: InputMap, gain: float,
                 output_map: OutputMap | None = None,
                 settings: CoastSettings | None = None,
                 schedule: tuple[Sequence[float], Sequence[float]] | None = None) -> None:
        if not (math.isfinite(gain) and 0.0 < gain <= MAX_GAIN):
            raise ValueError(f"coast gain must lie in (0, {MAX_GAIN:g}], got {gain!r}")
        self.schedule: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self._log_ends: list[float] = []     # ln of the schedule's ends (gain_at)
        if schedule is not None:
            ends, gains = (tuple(float(x) for x in schedule[0]),
                           tuple(float(x) for x in schedule[1]))
            check_schedule(ends, gains)
            if not ends:
                raise ValueError("an empty coast gain schedule: give None for the one gain")
            self.schedule = (ends, gains)
            self._log_ends = [math.log(e) for e in ends]
        self.model = model
        self.motor_map = motor_map
        self.gain = float(gain)
        self.output_map = output_map
        self.settings = settings if settings is not None else CoastSettings()
        self.dt_s = model.ts_s
        self._a = [float(x) for x in model.a]
        self._b = [float(x) for x in model.b]
        self._n = max(1, round(HORIZON_S / self.dt_s))
        self._u_full = float(motor_map(1.0))   # the linearised input at full PWM
        self._steady_n = max(1, round(self.settings.steady_s / self.dt_s))
        self.reset()

    def reset(self) -> None:
        """Forget the past, as at power-up (motor at rest, no pressure)."""
        na, nb, d = len(self._a), len(self._b), self.model.delay_samples
        self._z: deque[float] = deque([0.0] * max(na, 1), maxlen=max(na, 1))
        self._u: deque[float] = deque([0.0] * max(nb + d, 1), maxlen=max(nb + d, 1))
        self._refs: deque[float] = deque(maxlen=self._steady_n + 1)
        self._y = 0.0
        self.stopped = False        # the motor is held off after a stop
        self._e0 = math.nan         # the error the present rise started with
        self._spent = False         # this steady reference has had its stop
        self._topping = False       # the channel tops up a coast that ended short
        self._valid = False         # the last reading was a number
        self._since_stop = 0        # control steps since the stop
        self._armed = False         # a step, or a rise from rest: a stop may come
        self._ref = math.nan        # the last valid reference
        self._since_jump = 1 << 30  # control steps since the reference's last step
        self._again = False         # this step's rise had its second approach
        self._short_steps = 0       # shortened steps of the full rise so far
        self._end: float | None = None  # y_stop of this step, once computed
        self._scale = 1.0           # the coast gain's factor (adapt: this step's second rise)
        self._at_stop = (math.nan, math.nan)    # pressure and predicted end at the stop

    def observe(self, pressure_mpa: float, pressure_ref_mpa: float) -> None:
        """This step's measured pressure and reference (before deciding). A reading
        or reference that is not a number is left out and makes the reference
        count as moving (nothing is decided on it)."""
        y, ref = pressure_mpa, pressure_ref_mpa
        self._valid = math.isfinite(y) and math.isfinite(ref)
        jump = False
        if not self._valid:
            self._refs.clear()
        else:
            self._y = y
            self._z.append(y if self.output_map is None else self.output_map.scalar(y))
            self._refs.append(ref)
            # a step: the reference jumps by step_mpa and the engage share in one step
            move = abs(ref - self._ref)
            jump = (move >= self.settings.step_mpa
                    and move >= self.settings.engage * max(ref, self._ref))
            self._ref = ref
        self._since_stop += 1
        self._since_jump = 0 if jump else self._since_jump + 1
        self._end = None
        if jump:
            self._armed = True          # its error is taken at the first steady step
            self._e0 = math.nan
            self._new_reference()
        if not self._steady(ref):
            if not jump and not math.isnan(self._e0):
                self._armed = False     # moving after its step was judged: a ramp
            self._new_reference()

    def _new_reference(self) -> None:
        """A new reference (a step, or one that moves) may have its own stop."""
        self._spent = False
        self.stopped = self._topping = self._again = False
        self._short_steps = 0
        self._scale = 1.0

    def applied(self, motor_pwm: float) -> None:
        """The motor PWM applied this step (after the decision)."""
        self._u.append(float(self.motor_map(motor_pwm)))
        self._end = None

    def end_pressure_mpa(self, u_now: float = 0.0) -> float:
        """Where the pressure would end if the motor stopped now (``u_now`` 0:
        ``y_stop``, MPa), or after one more step at the linearised input ``u_now``.
        ``y_stop`` is computed once per step (the stop, the top-up, the bleed and the
        full rise all ask for it; only :meth:`observe` and :meth:`applied` change it)."""
        if u_now == 0.0 and self._end is not None:
            return self._end
        peak = peak_pressure_mpa(self._a, self._b, self.model.delay_samples, self.output_map,
                                 self._z, self._u, self._n, u_now)
        end = self._y + self._scale * self.gain_at(peak) * (peak - self._y)
        if u_now == 0.0:
            self._end = end
        return end

    def gain_at(self, peak_mpa: float) -> float:
        """The coast gain for a stop whose model-predicted end is ``peak_mpa``: the
        schedule's, interpolated in ``ln peak`` and held at its ends, with the full
        rise (its stops are the schedule's own: full PWM from rest); the one gain
        otherwise."""
        if self.schedule is None or not self.settings.full_rise or not peak_mpa > 0.0:
            return self.gain
        x, ends, gains = math.log(peak_mpa), self._log_ends, self.schedule[1]
        if x <= ends[0]:
            return gains[0]
        if x >= ends[-1]:
            return gains[-1]
        k = bisect.bisect_right(ends, x)
        w = (x - ends[k - 1]) / (ends[k] - ends[k - 1])
        return gains[k - 1] + w * (gains[k] - gains[k - 1])

    def _steady(self, ref: float) -> bool:
        if not self._valid:
            return False
        if self._since_jump < self._steady_n:
            # steady since its step: a step's rise may be stopped from the start
            since = list(self._refs)[-(self._since_jump + 1):]
            moved = max(since) - min(since)
        elif len(self._refs) <= self._steady_n:
            return False
        else:
            moved = max(self._refs) - min(self._refs)
        return moved < max(self.settings.steady_mpa, 0.01 * ref)

    def _approach(self, ref: float) -> bool:
        """A rise the stop is for (module notes), not yet stopped."""
        s = self.settings
        return (self._armed and not self._spent and not self.stopped and not self._topping
                and self._e0 >= s.engage * ref)

    def _ended_short(self, ref: float) -> bool:
        """After a stop: the coast is over and ended more than ``aim`` short, and the
        stop gives way to the channel's top-up; or, with ``full_rise``, it is
        predicted to end more than ``engage`` short, and a second full rise starts
        (once per step)."""
        # the last input applied reaches the output d + nb steps later (eq 17): no
        # coast is over before that, whatever a noisy reading suggests
        m = self.model
        if self._since_stop < m.delay_samples + m.nb:
            return False
        end = self.end_pressure_mpa()
        s = self.settings
        if s.full_rise and not self._again and end < (1.0 - s.engage) * ref:
            # short by a step's worth: one more full rise now, with its own stop (its
            # prediction holds what is still on its way), not after the coast
            y_stop, end_stop = self._at_stop
            if s.adapt > 0.0 and end_stop - y_stop > 0.05 * ref:
                # the first coast's shortfall: the second rise's coast, short too, is
                # predicted with the gain scaled by it (down to 1 - adapt, never up)
                seen = (end - y_stop) / (end_stop - y_stop)
                self._scale = max(1.0 - s.adapt, min(1.0, seen))
                self._end = None
            self.stopped = False
            self._again = True
            self._spent, self._armed, self._e0 = False, True, ref - self._y
            return True
        if end - self._y < 0.005 * ref and end < (1.0 - s.aim) * ref:
            self.stopped = False
            self._topping = True
            return True
        return False

    def bleed_pressure(self, pressure_ref_mpa: float) -> float | None:
        """During a coast, the predicted end where it passes the reference by more than
        ``bleed``: the valve channel acts on it instead of the reading, and bleeds off
        what the coast would carry past the reference. ``None`` otherwise. Call after
        :meth:`observe` when the supervisor holds."""
        if not (self.stopped and self._valid) or self.settings.bleed >= 1.0:
            return None                      # bleed 1: never
        end = self.end_pressure_mpa()
        return end if end > (1.0 + self.settings.bleed) * pressure_ref_mpa else None

    def holds_motor(self, pressure_ref_mpa: float, pressure_mpa: float) -> bool:
        """Whether the motor must stay off this step although the supervisor asks
        for it. Call after :meth:`observe`."""
        s = self.settings
        ref, y = pressure_ref_mpa, pressure_mpa
        if not self._steady(ref) or ref <= s.steady_mpa:
            return False
        if self.stopped:
            # off until the coast is over; then it ended short (the channel tops up)
            return not self._ended_short(ref)
        if self._topping:
            # the top-up ends within half the aim: the latched channel would otherwise
            # hold the motor against the pressure for the last percent
            if y >= (1.0 - 0.5 * s.aim) * ref:
                self._topping = False
                return True
            return False
        if not self._u[-1] > 0.0:              # the motor was off the step before
            self._armed, self._e0 = True, ref - y       # a rise from rest starts here
        elif self._armed and math.isnan(self._e0):
            self._e0 = ref - y                 # the first steady step after a step
        if not self._approach(ref):
            return False
        aim = (1.0 - s.aim) * ref
        if s.full_rise:
            # the shortened last step lands a little short (rise_input): within a tenth
            # of the aim it has landed, and no dribble of ever smaller shares follows
            aim -= LANDED * s.aim * ref
        # shortened steps for longer than the model's dead time and input order stop
        # it too: a plant slower than its model would otherwise be fed share after
        # share, the motor never off and the prediction held just short of the aim
        m = self.model
        if (self._short_steps > m.delay_samples + m.nb
                or self.end_pressure_mpa() >= aim):
            self._short_steps = 0
            self.stopped = True
            self._spent = True
            self._since_stop = 0
            self._at_stop = (self._y, self.end_pressure_mpa())
            return True
        return False

    def rise_input(self, pressure_ref_mpa: float) -> float | None:
        """With ``full_rise``, the linearised motor input of this step of an
        approach: full PWM's, or on the last step before the stop the share of it
        that makes the predicted coast end on the aim; ``None`` where the motor
        channel drives. Call after :meth:`holds_motor` let the motor run."""
        s = self.settings
        ref = pressure_ref_mpa
        if (not s.full_rise or not self._steady(ref) or ref <= s.steady_mpa
                or not self._approach(ref)):
            return None
        aim = (1.0 - s.aim) * ref
        end_full = self.end_pressure_mpa(self._u_full)
        if end_full <= aim:
            return self._u_full
        end_off = self.end_pressure_mpa()    # below the aim where holds_motor let it run
        self._short_steps += 1
        if not end_full > end_off:
            return 0.0                       # this step's input moves nothing
        # the share between stopping now and one more full step: the peak is a
        # maximum of responses linear in it, so convex, and this errs short (with one
        # gain; a schedule's gain moves with the peak: docs/model.md §28)
        return self._u_full * max(0.0, min(1.0, (aim - end_off) / (end_full - end_off)))

    def tops_up(self, pressure_ref_mpa: float, pressure_mpa: float) -> bool:
        """Whether to start the motor although the supervisor holds: after a stop,
        once the coast is over and it ended more than ``aim`` short (inside eq 40's
        band, where the supervisor would leave it). Call after :meth:`observe`."""
        ref = pressure_ref_mpa
        return self.stopped and self._steady(ref) and self._ended_short(ref)

    def released(self) -> None:
        """The valve acts: the stop is over (eq 40 lets the valve act only well
        above the reference)."""
        self.stopped = self._topping = False
