"""A plant with faults: commands, physics and readings altered from a fault's tick.

:class:`FaultyPlant` meets the plant contract (``ehb.plant.contract``) around
any plant. Faults of the reading (``sensor-*``) and of the commands
(``valve-stuck-*``, ``motor-open``, ``brown-out``, ``controller-loss``) work on
any plant; faults of the physics (``motor-short``, ``motor-stall``,
``supply-sag``, ``leak``, and the coasting rotor of ``motor-open`` and
``brown-out``) change the library plant's parameters through
:meth:`ehb.plant.Plant.retune` at the fault's tick, so they need a
:class:`~ehb.plant.SensedPlant`.

The wrapper also plays the unit's own part:

* the command watchdog (as ``ehb.rcp.safety.UnitSafety``): no new command for
  ``watchdog_periods`` control periods -> safe state (motor off, valve 6
  closed), then the fallback ``fallback_after_s`` later;
* the hydraulic fallback (:mod:`ehb.faults.fallback`), entered on
  :meth:`request_fallback` (the controller side's supervisor) or by the
  watchdog: the wheel pressure then follows the driver's pedal force;
* its own checks, around the library plant (``ehb.rcp.unit_checks``: the unit
  must know the sensor and the valve carrier): ``repeats_count`` is its count
  of pressure samples in a row that repeat the one before, as the unit sees
  every sample (what the supervisor's stuck check reads), and ``valve_faults``
  the count of ticks at which valve 6's driver did not do what the unit
  commanded (what its drive check reads); ``nan`` around any other plant.

With a ``twin`` (the same plant, healthy, stepped with the same commands; same
sensor seed) it records when the fault becomes observable: the first tick at
which what the unit reports differs from the healthy unit's report by more than
``3 sigma`` of the sensor noise (or a reading is not finite), the motor
current by more than 5 % of the stall current, the supply voltage by more
than 5 % of its nominal value, or valve 6's drive (the share of the tick its
coil is on) by more than 0.05; for ``controller-loss``, the
first control period that brings no command. ``safe_tick`` is the first tick
after the safe state was asked for at which both actuators are commanded off
(the valve's armature then closes within its stroke time, docs/model.md §7), or
the fallback has cut the pump circuit off (valves 1, 3, 5 closed: where valve 6
cannot be closed, that is the safe state).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ehb.faults.fallback import MasterCylinder
from ehb.faults.spec import KINDS, Fault
from ehb.params import PlantParams
from ehb.plant import PlantLike, PlantReading, SensedPlant, as_reading
from ehb.rcp.unit_checks import UnitChecks, known_params

#: how long a ``sensor-noise`` burst lasts (s)
NOISE_BURST_S = 0.1
#: a shorted sensor's reading, as a fraction of full scale (above the 0.5-4.5 V band)
SHORT_READING_FS = 1.1
#: physics faults: they need the library plant
PHYSICS = ("motor-short", "motor-stall", "supply-sag", "leak", "motor-open", "brown-out")


class FaultyPlant:
    """Any plant with ``faults`` injected at their times (module notes).

    Parameters
    ----------
    plant : PlantLike
        The healthy plant; a :class:`~ehb.plant.SensedPlant` for physics faults.
        Around a user's plant the default parameter set stands in for the data
        the wrapper needs (sensor full scale and noise, wheel compliance).
    faults : sequence of Fault
        What goes wrong, and when.
    twin : PlantLike, optional
        A second, healthy copy stepped with the controller's commands, for
        ``observable_tick``.
    pedal_force_n : callable, optional
        The driver's pedal force (N) at time ``t_s``; what the fallback brakes with
        (default: no force).
    cylinder : MasterCylinder, optional
        The fallback's master cylinder (default: docs/model.md §22).
    control_period_ticks : int
        Plant ticks per control period (the watchdog counts in these).
    watchdog_periods : int
        Control periods without a command before the unit's safe state.
    fallback_after_s : float
        From the watchdog's safe state to the fallback (s).
    seed : int
        Seed of the noise burst.
    """

    def __init__(self, plant: PlantLike, faults: Sequence[Fault], *,
                 twin: PlantLike | None = None,
                 pedal_force_n: Callable[[float], float] | None = None,
                 cylinder: MasterCylinder | None = None, control_period_ticks: int = 10,
                 watchdog_periods: int = 3, fallback_after_s: float = 0.1,
                 seed: int = 0) -> None:
        self.inner = plant
        self.faults = tuple(faults)
        for f in self.faults:
            if f.kind in PHYSICS and not isinstance(plant, SensedPlant):
                raise ValueError(f"fault {f.kind} changes the plant's physics and needs the "
                                 "library plant (ehb.plant.SensedPlant); a user's plant takes "
                                 "the sensor, valve and controller-loss faults only")
        if control_period_ticks < 1 or watchdog_periods < 1:
            raise ValueError("control_period_ticks and watchdog_periods must be >= 1")
        if not (math.isfinite(fallback_after_s) and fallback_after_s >= 0.0):
            raise ValueError(f"fallback_after_s must be >= 0, got {fallback_after_s!r}")
        self.twin = twin
        self.dt_s = plant.dt_s
        self.pedal_force_n = pedal_force_n
        self.cylinder = cylinder if cylinder is not None else MasterCylinder()
        self.n_ctrl = int(control_period_ticks)
        self.watchdog_ticks = int(watchdog_periods) * self.n_ctrl
        self.fallback_after_ticks = round(fallback_after_s / self.dt_s)
        self.seed = seed
        known = known_params(plant)
        self.params: PlantParams = known if known is not None else PlantParams()
        self._healthy = self.params
        #: what the unit knows of the hardware it watches (``known_params``): the
        #: library plant's parameters, or None around any other plant
        self.unit_params: PlantParams | None = known
        #: the unit's own checks on that hardware (``ehb.rcp.unit_checks``)
        self.unit_checks = UnitChecks(self, self.dt_s)
        self.reset()

    # -- contract -----------------------------------------------------------
    def reset(self, pressure_mpa: float = 0.0) -> None:
        """Healthy again, at rest at ``pressure_mpa``; every record cleared."""
        if isinstance(self.inner, SensedPlant):
            self.inner.plant.retune(self._healthy)
        self.inner.reset(pressure_mpa)
        if self.twin is not None:
            self.twin.reset(pressure_mpa)
        self._rng = np.random.default_rng(self.seed)
        self.unit_checks.reset()
        self.k = 0
        self._physics: tuple[str, ...] = ()
        self._last_out = float(pressure_mpa)
        self._held_cmd = (0.0, 0.0)
        self._last_current = 0.0
        self._p_fb = math.nan
        self._stuck: float | None = None
        self.params = self._healthy
        self.last_reading = PlantReading(float(pressure_mpa), float(pressure_mpa), 0.0,
                                         self._healthy.motor.supply_voltage_v, 0.0)
        self.observable_tick: int | None = None
        self.unit_safe_tick: int | None = None       # the watchdog's safe state
        self.fallback_tick: int | None = None
        self.safe_tick: int | None = None            # first tick with both actuators off
        self._safe_wanted_tick: int | None = None

    def request_fallback(self) -> None:
        """De-energise every valve: from the next tick the driver brakes through valves 2, 4."""
        if self.fallback_tick is None:
            self.fallback_tick = self.k

    def request_safe(self) -> None:
        """Note that the controller side asked for the safe state (for ``safe_tick``)."""
        if self._safe_wanted_tick is None:
            self._safe_wanted_tick = self.k

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
        """One tick with the faults active at its start (``k * dt_s``)."""
        t = self.k * self.dt_s
        active = [f for f in self.faults if t >= f.t_s]
        m, v = self._commands(t, active, motor_pwm, valve_pwm)
        self._apply_physics(t, active)
        if (self._safe_wanted_tick is not None and self.safe_tick is None
                and ((m == 0.0 and v == 0.0) or self.fallback_tick is not None)):
            self.safe_tick = self.k                    # both off, or the circuit isolated
        r = as_reading(self.inner.step(m, v))
        y_meas, y_true, current = r.pressure_mpa, r.pressure_true_mpa, r.motor_current_a
        supply, drive = r.supply_v, r.valve_drive
        if any(f.kind == "brown-out" and t < f.t_s + f.value for f in active):
            supply = 0.0                               # the actuators' supply is lost
        if self.fallback_tick is not None:
            y_meas, y_true = self._fallback(t, y_meas, y_true)
            current, drive = 0.0, 0.0                  # every valve de-energised
        y_meas = self._reading(t, active, y_meas)
        self.unit_checks.update(y_meas, self._unit_valve, drive)
        self.k += 1
        self._observe(t, motor_pwm, valve_pwm, y_meas, current, supply, drive)
        self._last_out = y_meas
        self._last_current = current
        self.last_reading = PlantReading(y_meas, y_true, current, supply, drive)
        return self.last_reading

    # -- the parts ----------------------------------------------------------
    def _commands(self, t: float, active: list[Fault], m: float,
                  v: float) -> tuple[float, float]:
        loss = any(f.kind == "controller-loss" for f in active)
        if loss:
            m, v = self._held_cmd                      # the drive holds the last duty
            first = next(f for f in active if f.kind == "controller-loss")
            # the first control period that brings no command
            k_miss = math.ceil(round(first.t_s / self.dt_s, 9) / self.n_ctrl) * self.n_ctrl
            if self.unit_safe_tick is None and self.k >= k_miss + self.watchdog_ticks:
                self.unit_safe_tick = self.k
                self._safe_wanted_tick = self.k
            if (self.unit_safe_tick is not None and self.fallback_tick is None
                    and self.k >= self.unit_safe_tick + self.fallback_after_ticks):
                self.fallback_tick = self.k
        else:
            self._held_cmd = (m, v)
        if self.unit_safe_tick is not None or self.fallback_tick is not None:
            m, v = 0.0, 0.0                            # safe state / valves de-energised
        self._unit_valve = v                           # what the unit asks its driver for
        for f in active:
            if f.kind == "valve-stuck-closed":
                v = 0.0
            elif f.kind == "valve-stuck-open":
                v = 1.0
            elif f.kind == "motor-open":
                m = 0.0
            elif f.kind == "brown-out" and t < f.t_s + f.value:
                m, v = 0.0, 0.0
            elif f.kind == "motor-short" and self._last_current > self._current_limit_a():
                # the drive's cycle-by-cycle limit: duty cut in proportion
                m *= self._current_limit_a() / self._last_current
        return m, v

    def _current_limit_a(self) -> float:
        """The drive's current limit: the healthy motor's stall current at full duty."""
        mp = self._healthy.motor
        return mp.supply_voltage_v / mp.resistance_ohm

    def _apply_physics(self, t: float, active: list[Fault]) -> None:
        kinds = tuple(f.kind for f in active if f.kind in PHYSICS
                      and not (f.kind == "brown-out" and t >= f.t_s + f.value))
        if kinds == self._physics or not isinstance(self.inner, SensedPlant):
            return
        p = self._healthy
        for f in active:
            if f.kind not in kinds:
                continue
            if f.kind == "motor-short":
                keep = 1.0 - f.value            # resistance and back-EMF scale with the turns
                p = replace(p, motor=replace(p.motor,
                                             resistance_ohm=p.motor.resistance_ohm * keep,
                                             emf_constant_vs=p.motor.emf_constant_vs * keep))
            elif f.kind == "motor-stall":
                p = replace(p, motor=replace(p.motor, coulomb_friction_nm=20.0,
                                             breakaway_torque_nm=20.0))
            elif f.kind == "supply-sag":
                p = replace(p, motor=replace(p.motor, supply_voltage_v=f.value))
            elif f.kind == "leak":
                k_leak = f.value * 1e-6 / 10e6          # cm^3/s at 10 MPa -> m^3/(s Pa)
                p = replace(p, wheel=replace(p.wheel,
                                             leak_m3_per_s_pa=min(p.wheel.leak_m3_per_s_pa
                                                                  + k_leak, 1e-11)))
            elif f.kind in ("motor-open", "brown-out"):
                # no drive: the current cannot reverse, the rotor coasts (docs/model.md §2)
                p = replace(p, motor=replace(p.motor, drive_quadrants=1))
        self.inner.plant.retune(p)
        self.params = p
        self._physics = kinds

    def _fallback(self, t: float, y_meas: float, y_true: float) -> tuple[float, float]:
        if math.isnan(self._p_fb):
            self._p_fb = y_true if math.isfinite(y_true) else y_meas
        force = self.pedal_force_n(t) if self.pedal_force_n is not None else 0.0
        p_mc = self.cylinder.pressure_mpa(force, self._healthy)
        # wheels behind the lines: first-order lag tau = (RT + RH)(Cw + Ch), exact over a tick
        a = 1.0 - math.exp(-self.dt_s / self.cylinder.lag_s(self._healthy))
        self._p_fb += a * (p_mc - self._p_fb)
        noise = y_meas - y_true if math.isfinite(y_true) else 0.0   # the sensor stays
        return max(self._p_fb + noise, 0.0), self._p_fb

    def _reading(self, t: float, active: list[Fault], y: float) -> float:
        for f in active:
            if f.kind == "sensor-stuck":
                return self._stuck_value(f)
            if f.kind == "sensor-dropout" and t < f.t_s + f.value:
                return self._last_out
            if f.kind == "sensor-nan":
                return math.nan
            if f.kind == "sensor-high":
                return SHORT_READING_FS * self.params.sensor.pressure_range_mpa
            if f.kind == "sensor-offset":
                y += f.value
            elif f.kind == "sensor-drift":
                y += f.value * (t - f.t_s)
            elif f.kind == "sensor-noise" and t < f.t_s + NOISE_BURST_S:
                y += f.value * float(self._rng.standard_normal())
        return y

    def _stuck_value(self, f: Fault) -> float:
        if self._stuck is None:
            self._stuck = self._last_out           # the reading freezes where it was
        return self._stuck

    def _observe(self, t: float, m_cmd: float, v_cmd: float, y: float, current: float,
                 supply: float = math.nan, drive: float = math.nan) -> None:
        if self.observable_tick is not None or not any(t >= f.t_s for f in self.faults):
            if self.twin is not None and self.observable_tick is None:
                self.twin.step(m_cmd, v_cmd)
            return
        loss = [f for f in self.faults if f.kind == "controller-loss" and t >= f.t_s]
        if loss:
            k_miss = math.ceil(round(loss[0].t_s / self.dt_s, 9) / self.n_ctrl) * self.n_ctrl
            if self.k >= k_miss:
                self.observable_tick = k_miss
        if self.twin is None or self.observable_tick is not None:
            return
        ref = as_reading(self.twin.step(m_cmd, v_cmd))
        sigma = max(self._healthy.sensor.pressure_noise_mpa,
                    self._healthy.sensor.pressure_resolution_mpa)
        i_stall = self._current_limit_a()
        v_nom = self._healthy.motor.supply_voltage_v
        seen = (not math.isfinite(y) or abs(y - ref.pressure_mpa) > 3.0 * sigma
                or (math.isfinite(current) and math.isfinite(ref.motor_current_a)
                    and abs(current - ref.motor_current_a) > 0.05 * i_stall)
                or (math.isfinite(supply) and math.isfinite(ref.supply_v)
                    and abs(supply - ref.supply_v) > 0.05 * v_nom)
                or (math.isfinite(drive) and math.isfinite(ref.valve_drive)
                    and abs(drive - ref.valve_drive) > 0.05))
        if seen:
            self.observable_tick = self.k

    def repeats_count(self) -> float:
        """The unit's count of repeated pressure samples; ``nan`` where it cannot count
        (a plant whose sensor it does not know)."""
        return self.unit_checks.repeats_count()

    def valve_faults(self) -> float:
        """The unit's count of ticks at which valve 6's driver contradicted its command;
        ``nan`` where the plant gives no driver feedback or its carrier is not known."""
        return self.unit_checks.valve_faults()

    def describe(self) -> str:
        """The injected faults, one line."""
        return ", ".join(f"{f.spec} ({KINDS[f.kind].what})" for f in self.faults)
