"""The two real-time parts of the bench: the hydraulic unit and the controller.

``UnitNode`` runs a plant (the library's ``SensedPlant``, or any object that
meets ``ehb.plant.PlantLike``: ``dt_s``, ``reset(pressure_mpa)``,
``step(motor_pwm, valve_pwm) -> measured pressure``) at its tick (1 kHz),
applies the PWM frames it receives, and sends a status frame every tick with
the wheel-pressure reading, the pedal angle and the current (and, once per
control period, the supply voltage, where the plant reports it, and the count of
pressure samples in a row that repeat the one before, the unit's own sensor
monitoring, ``ehb.rcp.unit_checks.SampleRepeats``, and its count of ticks at
which valve 6's driver contradicted its command, ``ValveDriveCheck``, where the
plant reports the driver's feedback). A plant with
faults (``ehb.faults.FaultyPlant``) is such a plant: its faults act by its tick
count, which is the unit's tick; the unit asks it for the hydraulic fallback
(``request_fallback``, where it has one) when its safety logic latches it, so the
wheels then follow the driver's foot. ``commands_lost_from_s`` plays the loss
of the controller: from then on no command frame reaches the unit.

``ControllerNode`` runs any controller of the library (the contract of
``ehb.control.base``), unchanged, at its own period: it reads the latest
status frame, takes the reference from the maneuver (or from the pedal angle
through ``ehb.pedal.chain.PedalChain``, as ``ehb simulate`` does), steps the
controller and sends the PWM frame.

Each node does one period's work in ``tick(k)``; ``run`` paces ``tick`` on
absolute deadlines (``Pacer``), and ``ehb.rcp.run.run_lockstep`` calls the two
nodes' ticks in a fixed order without a clock, so faults can be driven by
tick and their effects asserted by tick.

Safety (both checked by tests):

* the unit's logic is ``ehb.rcp.safety.UnitSafety``: off until the first valid
  command, safe state (motor off, valve closed) on a frame that fails its E2E
  check or asks for it, or after ``timeout_periods`` control periods without a
  valid command, and the hydraulic fallback latched when the fault lasts
  ``fallback_s`` (docs/model.md §22); every entry is counted and logged;
* the controller holds a safe output (both PWM 0) until the first valid status
  frame, and when none arrived for ``timeout_periods`` of its periods (counted
  as a safe-state entry).

A controller that watches the unit (one with an ``attach_unit`` method, as
``ehb.faults.Supervisor``) is handed the unit's last reported motor current,
supply voltage, count of repeated samples and valve-driver check, and two
requests: the safe state (``Mode`` 1 in every command frame from then on) and
the hydraulic fallback (``Mode`` 2); the unit's safety logic acts on them as on
its own timeout.
"""

from __future__ import annotations

import math

import can
import numpy as np

from ehb.control.base import Controller, PedalInput
from ehb.params import PlantParams
from ehb.pedal.chain import PedalChain, pedal_angle_sensor
from ehb.pedal.profiles import PedalProfile
from ehb.plant.contract import PlantLike, PlantReading, SensedPlant, as_reading
from ehb.rcp.mdflog import MdfLog
from ehb.rcp.node_base import (  # noqa: F401 - public here too
    CONTROLLER_CHANNELS,
    UNIT_CHANNELS,
    Event,
    NodeReport,
    _Node,
    shared_start,
    summary,
)
from ehb.rcp.protocol import (
    CTRL_ID,
    MODE_FALLBACK,
    MODE_NORMAL,
    MODE_SAFE,
    NO_CURRENT_A,
    NO_READING_MPA,
    NO_REPEATS,
    NO_SUPPLY_V,
    NO_VALVE_CHECK,
    OK,
    STATUS_ID,
    STATUS_OK,
    SUPPLY_ID,
    E2EChecker,
    E2EProtector,
    decode,
)
from ehb.rcp.safety import UnitSafety
from ehb.rcp.unit_checks import UnitChecks
from ehb.sim.maneuvers import Maneuver
from ehb.ticks import whole_multiple


class UnitNode(_Node):
    """The simulated hydraulic unit on the bus.

    ``plant`` (default: the library's plant with its seeded pressure sensor)
    is stepped once per tick; its reading is what the status frame carries.
    From ``commands_lost_from_s`` (s) on, no command frame reaches the unit
    (the controller is lost; they are drained and dropped).
    """

    def __init__(self, bus: can.BusABC, params: PlantParams | None = None,
                 plant: PlantLike | None = None, pedal: PedalProfile | None = None,
                 initial_pressure_mpa: float = 0.0, control_period_s: float = 0.01,
                 timeout_periods: int = 3, fallback_s: float = 0.5, seed: int = 0,
                 log: str | None = None, commands_lost_from_s: float | None = None) -> None:
        self.bus = bus
        self.params = params if params is not None else PlantParams()
        self.plant: PlantLike = plant if plant is not None else SensedPlant(self.params, seed)
        self.dt_s = self.plant.dt_s
        self.timeout_ticks = whole_multiple(timeout_periods * control_period_s, self.dt_s,
                                            "command timeout vs unit tick")
        self.fallback_ticks = round(fallback_s / self.dt_s)
        self.supply_every = max(1, round(control_period_s / self.dt_s))
        # the unit's own checks, where it knows its sensor and valve carrier (the
        # library plant, also inside a FaultyPlant): ``ehb.rcp.unit_checks``
        self._checks = UnitChecks(self.plant, self.dt_s)
        self.lost_from_tick = (None if commands_lost_from_s is None
                               else math.ceil(round(commands_lost_from_s / self.dt_s, 9)))
        self.pedal = pedal
        self.p0 = initial_pressure_mpa
        self.pedal_sensor = pedal_angle_sensor(self.params.sensor, self.dt_s, seed)
        self.log = MdfLog(log, UNIT_CHANNELS, "ehb bench: hydraulic unit") if log else None
        self.report = NodeReport()
        # load the compiled kernel now, not inside the first paced tick
        self.plant.reset(self.p0)
        self._supply0 = as_reading(self.plant.step(0.0, 0.0)).supply_v   # at rest: the supply
        self.reset()

    def reset(self) -> None:
        """Power-up: plant at the initial pressure, unarmed, counters at zero."""
        self.plant.reset(self.p0)
        self.safety = UnitSafety(self.timeout_ticks, max(1, self.fallback_ticks))
        self._status_tx = E2EProtector("UnitStatus")
        self._supply_tx = E2EProtector("UnitSupply")
        self._checker = E2EChecker(CTRL_ID)
        self._reading = PlantReading(self.p0, self.p0, 0.0, self._supply0)
        self._checks.reset()
        self._um = self._uv = 0.0
        self._angle = 0.0
        self.report = NodeReport()

    def tick(self, k: int) -> None:
        """Tick ``k``: commands in, safety, status frame out, the plant one tick."""
        rep = self.report
        t = k * self.dt_s
        # 1. commands from the bus, each checked (E2E) before it may act
        lost = self.lost_from_tick is not None and k >= self.lost_from_tick
        if lost and k == self.lost_from_tick:
            rep.events.append(Event(k, t, "controller lost: no command reaches the unit"))
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            if msg.arbitration_id != CTRL_ID or lost:
                continue
            data = bytes(msg.data)
            rep.frames_received += 1
            verdict = self._checker.check(data)
            sig = decode(CTRL_ID, data) if verdict == OK else None
            if verdict != OK:
                rep.frames_bad += 1
            mode = int(sig["Mode"]) if sig is not None else MODE_NORMAL
            applies = self.safety.frame(k, verdict, mode == MODE_SAFE, mode == MODE_FALLBACK)
            if applies and sig is not None:
                self._um = min(max(float(sig["MotorPwm"]), 0.0), 1.0)
                self._uv = min(max(float(sig["ValvePwm"]), 0.0), 1.0)
        for text in self.safety.tick(k):
            rep.events.append(Event(k, t, text))
        rep.safe_state_entries = self.safety.safe_entries
        if self.safety.fallback and not rep.fallback:
            # the de-energised valves 2 and 4: the driver's foot brakes (docs/model.md §22)
            request = getattr(self.plant, "request_fallback", None)
            if request is not None:
                request()
        rep.fallback = self.safety.fallback
        am, av = (self._um, self._uv) if self.safety.actuate else (0.0, 0.0)
        # 2. the status frame: the latest reading, the pedal angle sensor
        r = self._reading
        if self.pedal is not None:
            travel = float(self.pedal.travel(np.array([t]))[0])
            self._angle = self.pedal_sensor.sample(travel * self.pedal_sensor.deg_per_mm, k)
        status = self.safety.status
        current = (r.motor_current_a if math.isfinite(r.motor_current_a)
                   else NO_CURRENT_A)            # the plant reports no current
        reading = r.pressure_mpa if math.isfinite(r.pressure_mpa) else NO_READING_MPA
        self.bus.send(self._status_tx.frame(Status=status, WheelPressure=reading,
                                            PedalAngle=self._angle, MotorCurrent=current))
        rep.frames_sent += 1
        if k % self.supply_every == 0:
            supply = r.supply_v if math.isfinite(r.supply_v) else NO_SUPPLY_V
            n_rep, n_valve = self._checks.repeats_count(), self._checks.valve_faults()
            repeats = NO_REPEATS if math.isnan(n_rep) else int(min(n_rep, NO_REPEATS - 1))
            checked = (NO_VALVE_CHECK if math.isnan(n_valve)
                       else int(min(n_valve, NO_VALVE_CHECK - 1)))
            self.bus.send(self._supply_tx.frame(
                SupplyVoltage=supply, PressureRepeats=repeats, ValveDriveFaults=checked))
            rep.frames_sent += 1
        row = (r.pressure_true_mpa, r.pressure_mpa, am, av, r.motor_current_a, float(status),
               self._angle, r.supply_v)
        rep.t.append(t)
        rep.rows.append(row)
        if self.log is not None:
            self.log.add(t, *row)
        # 3. the plant, one tick; the unit sees every sample of its sensor
        self._reading = as_reading(self.plant.step(am, av))
        self._checks.update(self._reading.pressure_mpa, av, self._reading.valve_drive)


class ControllerNode(_Node):
    """Any controller of the library, closing the loop over the bus."""

    def __init__(self, bus: can.BusABC, controller: Controller, maneuver: Maneuver,
                 params: PlantParams | None = None, timeout_periods: int = 3,
                 log: str | None = None) -> None:
        self.bus = bus
        self.controller = controller
        self.maneuver = maneuver
        self.params = params if params is not None else PlantParams()
        self.dt_s = controller.dt_s
        self.timeout_periods = timeout_periods
        self.log = MdfLog(log, CONTROLLER_CHANNELS, "ehb bench: controller") if log else None
        # the pedal chain of ehb simulate, stepped on each status frame's angle
        self.pedal_chain = PedalChain(self.params.sensor, self.dt_s)
        attach = getattr(controller, "attach_unit", None)
        if callable(attach):             # a supervisor: the unit's reports, and two requests
            attach(current_source=lambda: self.current_a, supply_source=lambda: self.supply_v,
                   repeats_source=lambda: self.repeats,
                   drive_source=lambda: self.valve_faults, on_safe=self.request_safe,
                   on_fallback=self.request_fallback, unit_ok_source=lambda: self.unit_ok)
        self.reset()

    def reset(self) -> None:
        """Power-up: no pressure frame seen yet, the controller and pedal chain reset."""
        self.controller.reset()
        self.pedal_chain.reset()
        self._tx = E2EProtector("CtrlCmd")
        self._checker = E2EChecker(STATUS_ID)
        self._supply_checker = E2EChecker(SUPPLY_ID)
        self._y: float | None = None
        self._k = 0
        self.current_a = math.nan        # the unit's last reported motor current (A)
        self.supply_v = math.nan         # and supply voltage (V)
        self.repeats = math.nan          # and count of repeated pressure samples
        self.valve_faults = math.nan     # and its count of valve-driver faults
        self.unit_ok = False             # and whether it drove the actuators (Status ok)
        self.mode = MODE_NORMAL
        self._angle = 0.0
        self._last_valid = -10 ** 9
        self._holding = False
        self.report = NodeReport()

    def request_safe(self) -> None:
        """Ask the unit for its safe state in every command frame from now on."""
        self.mode = max(self.mode, MODE_SAFE)
        found = getattr(self.controller, "detection", None)     # a supervisor's (t, detector)
        why = f": {found[1]}" if isinstance(found, tuple) and len(found) == 2 else ""
        self.report.events.append(Event(self._k, self._k * self.dt_s,
                                        "safe state requested" + why))

    def request_fallback(self) -> None:
        """Ask the unit for the hydraulic fallback in every command frame from now on."""
        self.mode = MODE_FALLBACK
        self.report.events.append(Event(self._k, self._k * self.dt_s, "fallback requested"))

    def _reference(self, t: float) -> tuple[float, PedalInput | None]:
        m = self.maneuver
        if m.pedal is None:
            return float(m.reference(np.array([t]))[0]), None
        pedal, ref = self.pedal_chain.step(self._angle)
        return ref, pedal

    def tick(self, k: int) -> None:
        """Control period ``k``: the latest valid status in, one PWM frame out."""
        rep = self.report
        t = k * self.dt_s
        self._k = k
        latest: bytes | None = None
        oks: list[bool] = []             # each valid status frame's Status == ok, in order
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == SUPPLY_ID:
                data = bytes(msg.data)
                rep.frames_received += 1
                if self._supply_checker.check(data) == OK:
                    sup = decode(SUPPLY_ID, data)
                    v = float(sup["SupplyVoltage"])
                    self.supply_v = math.nan if v >= NO_SUPPLY_V else v
                    n = int(sup["PressureRepeats"])
                    self.repeats = math.nan if n >= NO_REPEATS else float(n)
                    n = int(sup["ValveDriveFaults"])
                    self.valve_faults = math.nan if n >= NO_VALVE_CHECK else float(n)
                else:
                    rep.frames_bad += 1
                continue
            if msg.arbitration_id != STATUS_ID:
                continue
            data = bytes(msg.data)
            rep.frames_received += 1
            if self._checker.check(data) == OK:
                latest = data
                oks.append(data[1] >> 4 == STATUS_OK)     # Status: bits 12-15 (the DBC)
            else:
                rep.frames_bad += 1
        if oks:
            # a frame's reading is of the unit tick before it, made under the Status the
            # frame before carried: the commands of the period just ended acted where the
            # frames before the latest one say ok
            self.unit_ok = all(oks[:-1]) if len(oks) > 1 else oks[0]
        if latest is not None:
            sig = decode(STATUS_ID, latest)
            y = float(sig["WheelPressure"])
            self._y = math.nan if y >= NO_READING_MPA else y       # the unit has no reading
            current = float(sig["MotorCurrent"])
            self.current_a = math.nan if current >= NO_CURRENT_A else current
            self._angle = float(sig["PedalAngle"])
            self._last_valid = k
        stale = self._y is None or k - self._last_valid > self.timeout_periods
        r, pedal = self._reference(t)
        if stale:
            if not self._holding and self._y is not None:   # frames stopped (not: none yet)
                rep.safe_state_entries += 1
                rep.events.append(Event(k, t, "safe hold: no pressure frames"))
            self._holding = True
            if getattr(self.controller, "detection", None) is None:
                self.controller.reset()   # a supervisor that has found a fault keeps it
            um = uv = 0.0
        else:
            if self._holding:
                self._holding = False
                rep.events.append(Event(k, t, "pressure frames back"))
            y = self._y if self._y is not None else 0.0
            cmd = self.controller.step(t, r, y, pedal)
            um, uv = cmd.motor_pwm, cmd.valve_pwm
        self.bus.send(self._tx.frame(MotorPwm=um, ValvePwm=uv, Mode=self.mode))
        rep.frames_sent += 1
        row = (r, math.nan if self._y is None else self._y, um, uv, float(self._holding))
        rep.t.append(t)
        rep.rows.append(row)
        if self.log is not None:
            self.log.add(t, *row)
