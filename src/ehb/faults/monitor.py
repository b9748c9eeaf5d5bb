"""Fault detection and reaction on the controller side: a supervisor around any controller.

:class:`Supervisor` meets the controller contract (``ehb.control.base``) and
wraps any controller. Every control period it checks the measured pressure
``y(k)`` (and the motor current and the supply voltage, where the unit reports
them) against what it
knows: the sensor's data, the motor's data and the models identified on the
plant. The first detector that fires puts the unit in its safe state (motor
off, valve 6 closed: the check valves and the closed valve hold the pressure,
docs/model.md §3, §6); ``fallback_after_s`` later the supervisor asks for the
hydraulic fallback (``on_fallback``), since a unit that has seen a fault does
not go back to by-wire braking before power-up (as the bench's
``ehb.rcp.safety.UnitSafety`` latches). It asks at once, before that, when the
driver asks for more than the safe state holds: the reference (from the pedal
sensor, not the pressure sensor) rising more than ``FALLBACK_NOW_RISE_MPA``
above its value at the detection. Only the foot on the master cylinder can
raise the pressure then; waiting would leave the driver below the fallback.
It asks at once, too, when valve 6's driver was found not following its
command (``valve-drive``): stuck on, it drains the wheels through valve 6
whatever the safe state commands, and only the fallback's normally closed
valves 1, 3 and 5 cut that circuit off (docs/model.md §22).

The detectors and their thresholds (:class:`MonitorSettings`, derived from
the parameters and the identification, never tuned on the faults):

* **supply**: the actuators' supply voltage, as the unit measures it, below
  ``UNDERVOLTAGE_FRACTION`` (0.8) of the supply the models were identified at.
  The motor's stall torque and no-load speed scale with the supply, and so does
  the pump's flow per unit of duty: below that the plant's gain is under 0.8 of
  eq 17's, the floor of the band within which the self-tuning GPC accepts a
  gain (``ehb.control.selftuning``);
* **valve drive** (where the unit checks valve 6's driver against its own
  commands, tick by tick: ``ehb.rcp.unit_checks.ValveDriveCheck``): the coil on in a tick commanded
  off, or never on through a 20 ms carrier period and a tick commanded on: a
  driver stuck on or off. A healthy driver never does either, so the count must
  stay 0. A jammed armature with a healthy driver is not seen here, only by the
  pressure checks below;
* **range**: ``y`` not finite, below zero or at or above the sensor's full
  scale (a healthy sensor clips to ``[0, full scale]``; the controllers never
  ask for pressures near full scale);
* **rate**: ``|y(k) - y(k-1)|`` above the fastest change the hydraulics allow
  in one period (pump at the motor's no-load speed into the compliances;
  valve 6 fully open, eq 39) plus ``6 sqrt(2) sigma`` of sensor noise;
* **stuck**: where the unit reports it, the unit's own count of samples in a
  row above ``3 sigma`` that repeat the one before, at the sensor's rate
  (``ehb.rcp.unit_checks.SampleRepeats``, ten samples per period here),
  reaching ``n_stuck_samples - 1``: ``n_stuck_samples`` is the least number
  that ``n`` readings of a healthy sensor land in one quantisation step with a
  probability below ``1e-6`` shared among a period's samples (``sum_j P_j^n``,
  the noise's mass ``P_j`` in step ``j``: 9 samples, 9 ms, on the default
  sensor), so a frozen or lost sensor is found at the first or second control
  sample after it freezes. Where the unit does not report it: ``n_stuck``
  equal control samples in a row above ``3 sigma``, sized the same way for
  ``1e-6`` per sample on the coarser of the sensor's step and the bench bus's
  (8 samples, 70 ms), times the samples a slower sensor holds;
* **residual** (eq 17): ``r = y(k) - yhat(k)``, the one-step prediction of the
  pressurising model from the measured past and the applied, linearised motor
  inputs, while valve 6 has been closed for ``valve_quiet + na`` periods (its
  delay, and the ``na`` past readings of eq 17 free of its last pulse) and
  every motor input the model remembers is above ``HOLD_MARGIN`` (1.1) times
  ``y(k-1)/K`` (``K`` eq 17's static gain), the input that holds the present
  pressure at stall: then the pump delivers and the plant is the linear model;
  below it the check valves close and the pressure holds where eq 17 would let
  it fall (the 10 % margin is for the identified gain's error); threshold
  ``6 sqrt(sigma^2 (1 + a1^2 + a2^2) + sigma_m^2)`` with ``sigma_m`` the model's
  one-step RMS error on the identification's validation records;
* **window residual**: the sum of the last ``W`` one-step residuals, against
  ``6 sqrt(sigma^2 |conv(1_W, A)|^2 + sigma_mW^2)`` (``sigma_mW`` the RMS of
  such sums on the validation records);
* **release** (eq 39): valve 6 open over the window (after eq 18's delay), the
  pressure must fall by at least a quarter of what the orifice law says for the
  linearised valve input, when that fall is at least twice the noise (eq 18's
  single coefficient averages the orifice's pressure dependence away);
* **hold** (eqs 7-8 and the check valves): valve 6 closed (after its delay),
  the mean of the last ``W`` readings may not fall below the mean of the ``W``
  before by more than ``6 sigma sqrt(2/W)`` (the pump cannot lower the
  pressure), nor, with the motor off too, rise above it;
* **rise**: the motor commanded off for ``RISE_WINDOW`` (30) periods after its
  delayed flow and ``n_spin`` periods of run-down, yet the least-squares slope of those
  readings above six standard deviations of a slope of 30 noisy readings
  (0.25 MPa/s on the default sensor): neither the leak nor valve 6 can raise
  the pressure, so a climbing reading is a drifting sensor;
* **current**, **current while turning**, **current model**: the motor current
  the unit reports against the motor's data and eq 1 (``CurrentChecks``,
  ``ehb.faults.current_checks``).

Symbols: ``y`` measured pressure (MPa), ``um`` linearised motor input, ``vm``
motor duty, ``sigma`` sensor noise (MPa), ``Vs``, ``Rm``, ``Cemf``, ``Tc``
as in docs/model.md §2.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from ehb.control.base import Controller, PedalInput, PwmCommand
from ehb.faults.current_checks import (  # noqa: F401 - public here too
    CURRENT_MODEL_FRACTION,
    SLOW_ROTOR_FRACTION,
    STALL_CURRENT_MARGIN,
    TURNING_FRACTION,
    CurrentChecks,
)
from ehb.faults.pressure_checks import (  # noqa: F401 - public here too
    RELEASE_FRACTION,
    RISE_WINDOW,
    PressureChecks,
    ls_slope,
    slope_std_per_noise,
)
from ehb.faults.thresholds import (  # noqa: F401 - public here too
    STUCK_FALSE_ALARM,
    UNDERVOLTAGE_FRACTION,
    WINDOW,
    MonitorSettings,
    MotorData,
)
from ehb.lti import ARXModel
from ehb.maps import InputMap

#: the residuals are judged while every input eq 17 remembers is above this multiple of
#: the input that holds the present pressure at stall (y / K): the pump delivers
HOLD_MARGIN = 1.1


#: during the safe hold, a rise of the reference above its value at the detection by
#: more than this (MPa) asks for the fallback at once: the driver wants more than the
#: hold gives. The reference comes from the pedal sensor (eq 22 of its filtered
#: travel): 0.1 MPa is well above the wobble its 0.1 mm steps give a held pedal.
FALLBACK_NOW_RISE_MPA = 0.1


class Supervisor(PressureChecks):
    """Detectors and reaction around ``controller`` (module notes).

    Parameters
    ----------
    controller : Controller
        Any controller of the contract; it runs while nothing is detected.
    motor_model : ARXModel
        The identified pressurising model (eq 17).
    motor_map, valve_map : InputMap
        The identified input maps (eq 9): applied duties to linearised inputs.
    settings : MonitorSettings
    current_source : callable, optional
        Returns the motor current (A) the unit reported last; ``None``: no current check.
    supply_source : callable, optional
        Returns the supply voltage (V) the unit reported last; ``None`` (or a ``nan``
        reading): no supply check.
    on_safe, on_fallback : callable, optional
        Called once when the safe state, then the fallback, is asked for.

    Attributes
    ----------
    detection : tuple of (float, str) or None
        Time (s) and detector of the first detection.
    fallback_t_s : float or None
        When the fallback was asked for.
    """

    def __init__(self, controller: Controller, motor_model: ARXModel, motor_map: InputMap,
                 valve_map: InputMap, settings: MonitorSettings, *,
                 current_source: Callable[[], float] | None = None,
                 supply_source: Callable[[], float] | None = None,
                 repeats_source: Callable[[], float] | None = None,
                 drive_source: Callable[[], float] | None = None,
                 on_safe: Callable[[], None] | None = None,
                 on_fallback: Callable[[], None] | None = None) -> None:
        self.controller = controller
        self.model = motor_model
        sg = motor_model.static_gain()
        self._gain_k = sg if math.isfinite(sg) and sg > 0 else 0.0
        self.motor_map = motor_map
        self.valve_map = valve_map
        self.settings = settings
        self.attach_unit(current_source=current_source, supply_source=supply_source,
                         repeats_source=repeats_source, drive_source=drive_source,
                         on_safe=on_safe, on_fallback=on_fallback)
        self.name = f"{controller.name}+monitor"
        self.dt_s = controller.dt_s
        self.reset()

    def attach_unit(self, *, current_source: Callable[[], float] | None = None,
                    supply_source: Callable[[], float] | None = None,
                    repeats_source: Callable[[], float] | None = None,
                    drive_source: Callable[[], float] | None = None,
                    on_safe: Callable[[], None] | None = None,
                    on_fallback: Callable[[], None] | None = None,
                    unit_ok_source: Callable[[], bool] | None = None) -> None:
        """Take the unit's reports and requests from the bench's controller node
        (``ehb.rcp.nodes.ControllerNode``): what the unit reports last, how to ask it
        for the safe state and the fallback, and whether it applied the commands of
        the period just ended (``unit_ok_source``: False while the unit is unarmed or
        in its own safe state, when it drove neither actuator); ``repeats_source``: how
        many of the unit's latest pressure samples, at the sensor's own rate, repeated the
        one before (``SampleRepeats``; ``nan``: not reported); ``drive_source``: the
        unit's count of ticks at which valve 6's driver did not do what it commanded
        (``ValveDriveCheck``; ``nan``: not reported)."""
        self.current_source = current_source
        self.supply_source = supply_source
        self.repeats_source = repeats_source
        self.drive_source = drive_source
        self.on_safe = on_safe
        self.on_fallback = on_fallback
        self.unit_ok_source = unit_ok_source

    def reset(self) -> None:
        """Forget all state, as at power-up (and the detections)."""
        self.controller.reset()
        self._y: list[float] = []
        self._um: list[float] = []         # linearised motor input applied per period
        self._uv: list[float] = []         # linearised valve input applied per period
        self._vm: list[float] = []
        self._r: list[float] = []          # one-step residuals (nan: not computed)
        self._same = 0
        self._current = CurrentChecks(self.settings)
        self.detection: tuple[float, str] | None = None
        self.fallback_t_s: float | None = None
        self._ref_at_detection = 0.0

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        """Check, then either the wrapped controller's command or the safe state."""
        if self.unit_ok_source is not None and self._vm and not self.unit_ok_source():
            # the unit drove nothing over the period just ended (its own safe state):
            # what acted was zero, not what was commanded
            self._vm[-1] = 0.0
            self._um[-1] = float(self.motor_map(0.0))
            self._uv[-1] = float(self.valve_map(0.0))
        if self.detection is None:
            found = self._check(pressure_mpa)
            if found is not None:
                self.detection = (t_s, found)
                self._ref_at_detection = pressure_ref_mpa
                if self.on_safe is not None:
                    self.on_safe()
        if self.detection is not None:
            driver_wants_more = (pressure_ref_mpa
                                 > self._ref_at_detection + FALLBACK_NOW_RISE_MPA)
            # a valve driver that does not follow its command cannot be trusted to hold
            # valve 6 closed: only the fallback's normally closed valves 1, 3, 5 isolate it
            untrusted_valve = self.detection[1] == "valve-drive"
            if self.fallback_t_s is None and (
                    driver_wants_more or untrusted_valve
                    or t_s >= self.detection[0] + self.settings.fallback_after_s - 1e-9):
                self.fallback_t_s = t_s
                if self.on_fallback is not None:
                    self.on_fallback()
            cmd = PwmCommand(0.0, 0.0)                 # safe state: motor off, valve closed
        else:
            cmd = self.controller.step(t_s, pressure_ref_mpa, pressure_mpa, pedal)
        self._y.append(pressure_mpa)
        self._vm.append(cmd.motor_pwm)
        self._um.append(float(self.motor_map(cmd.motor_pwm)))
        self._uv.append(float(self.valve_map(cmd.valve_pwm)))
        return cmd

    # -- the detectors -------------------------------------------------------
    def _check(self, y: float) -> str | None:
        s = self.settings
        supply = self.supply_source() if self.supply_source is not None else math.nan
        if supply < s.undervoltage_v:                    # (a nan supply: not reported)
            self._r.append(math.nan)
            return "supply"
        if not math.isfinite(y) or y < 0.0 or y >= s.full_scale_mpa:
            self._r.append(math.nan)
            return "range"
        if self._valve_drive_wrong():
            self._r.append(math.nan)
            return "valve-drive"
        if not self._y:
            self._r.append(math.nan)
            return None
        y1 = self._y[-1]
        margin = 6.0 * math.sqrt(2.0) * s.noise_mpa
        rise = s.rise_mpa_s * self.dt_s
        fall = y1 * (1.0 - math.exp(-s.fall_per_s * max(y1, 1e-3) ** (s.fall_exponent - 1.0)
                                    * self.dt_s))
        r = self._residual(y)
        self._r.append(r)
        if y - y1 > rise + margin or y1 - y > fall + margin:
            return "rate"
        self._same = self._same + 1 if (y == y1 and 3.0 * s.noise_mpa < y) else 0
        repeats = self.repeats_source() if self.repeats_source is not None else math.nan
        if math.isfinite(repeats):
            # the unit counts its raw samples at the sensor's rate: that count decides
            if s.n_stuck_samples and 3.0 * s.noise_mpa < y and repeats >= s.n_stuck_samples - 1:
                return "stuck"
        elif s.n_stuck and self._same >= s.n_stuck - 1:
            return "stuck"
        if abs(r) > s.residual_mpa:
            return "residual"
        last = self._r[-s.window:]
        if len(last) == s.window and not any(math.isnan(x) for x in last) \
                and abs(sum(last)) > s.window_residual_mpa:
            return "window-residual"
        if self._release_missing(y, margin):
            return "release"
        if self._hold_moves(y):
            return "hold"
        if self._rises_unpumped(y):
            return "rise"
        if self.current_source is not None:
            return self._current.check(self.current_source(), self._vm, self._y, supply)
        return None

    def _valve_drive_wrong(self) -> bool:
        """The unit's check of valve 6's driver (``ValveDriveCheck``) has counted a tick
        at which the driver did not do what it was commanded."""
        if self.drive_source is None:
            return False
        n = self.drive_source()
        return math.isfinite(n) and n > 0

    def _residual(self, y: float) -> float:
        """One-step residual of eq 17 while valve 6 has been quiet; nan otherwise."""
        m = self.model
        d, na, b = m.delay_samples, m.na, m.b
        need = max(na, d + b.size)
        # valve 6 quiet until its last pulse has acted (its delay) and has left the na
        # past readings the model regresses on: their fall is not the motor's doing
        quiet = self.settings.valve_quiet + na
        if len(self._y) < need or any(v > 0.0 for v in self._uv[-quiet:]):
            return math.nan
        # behind the check valves the pressure does not follow an input below the one
        # that holds it at stall, y/K (docs/model.md §3: the pump stops delivering, the
        # pressure holds where eq 17 lets it fall): judge only while every input the
        # model remembers keeps the pump delivering
        past = self._um[-(d + b.size + na):]
        k = self._gain_k
        hold = max(self._y[-1], 0.0) / k if k > 0.0 else math.inf
        if any(u <= HOLD_MARGIN * hold for u in past):
            return math.nan
        # yhat(k) = -a1 y(k-1) - a2 y(k-2) + b0 um(k-1-d) + b1 um(k-2-d)     (eq 17)
        yhat = -sum(m.a[i] * self._y[-1 - i] for i in range(na))
        yhat += sum(b[j] * self._um[-1 - d - j] for j in range(b.size))
        return y - yhat
