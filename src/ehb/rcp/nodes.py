"""The two real-time parts of the bench: the hydraulic unit and the controller.

``UnitNode`` runs a plant (the library's, or any object with ``dt_s``,
``reset(pressure_mpa)`` and ``step(motor_pwm, valve_pwm) -> pressure_mpa``) at
its tick (1 kHz), applies the PWM frames it receives, and sends a status frame
every tick with the wheel-pressure sensor, the pedal angle and the current.

``ControllerNode`` runs any controller of the library, unchanged, at its own
period: it reads the latest status frame, takes the reference from a maneuver
(or from the pedal angle through the Levant differentiator and eq 22), steps
the controller and sends the PWM frame.

Safety (both checked by tests):

* until the first valid command the unit keeps the motor off and the valve
  closed (status "safe"), without counting it as a fault; after that it goes
  to its safe state (motor off, valve closed) on a frame with a wrong CRC, a
  repeated or skipped counter, or when no valid command arrived for
  ``timeout_periods`` control periods; it leaves it after two valid frames
  in a row; a fault lasting ``fallback_s`` latches the hydraulic fallback mode
  (NOTES.md §1: valves de-energised, the driver brakes through the master
  cylinder), reported in the status; every entry is counted and logged;
* the controller holds a safe output (both PWM 0) until the first valid status
  frame, and when none arrived for ``timeout_periods`` of its periods (counted
  as a safe-state entry).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Protocol

import can
import numpy as np

from ehb.control.base import Controller
from ehb.params import PlantParams
from ehb.pedal.filters import LevantDifferentiator, LevantSettings
from ehb.pedal.profiles import PedalProfile
from ehb.pedal.reference import GaussianMap, travel_from_angle
from ehb.plant import kernel as K
from ehb.plant.model import Plant
from ehb.plant.sensors import PedalAngleSensor, PressureSensor
from ehb.rcp.mdflog import MdfLog
from ehb.rcp.pacing import Pacer, PacingStats
from ehb.rcp.protocol import (
    CTRL_ID,
    OK,
    STATUS_FALLBACK,
    STATUS_ID,
    STATUS_OK,
    STATUS_SAFE,
    E2EChecker,
    E2EProtector,
    decode,
)
from ehb.sim.maneuvers import Maneuver


class BenchPlant(Protocol):
    """What a user's own plant must offer to take the unit's side of the bus."""

    dt_s: float

    def reset(self, pressure_mpa: float = 0.0) -> None: ...

    def step(self, motor_pwm: float, valve_pwm: float) -> float: ...


class LibraryPlant:
    """The library's plant behind the ``BenchPlant`` interface (1 tick a step)."""

    def __init__(self, params: PlantParams) -> None:
        self.plant = Plant(params)
        self.dt_s = self.plant.dt_s
        self._out = K.empty_outputs(1)
        self.current_a = 0.0

    def reset(self, pressure_mpa: float = 0.0) -> None:
        self.plant.reset(pressure_mpa)

    def step(self, motor_pwm: float, valve_pwm: float) -> float:
        self.plant.advance_into(motor_pwm, valve_pwm, 1, self._out, 0)
        self.current_a = float(self._out[0, K.O_IM])
        return float(self._out[0, K.O_Y] * 1e-6)


@dataclass
class NodeReport:
    """What a node counted, and its pacing."""

    frames_sent: int = 0
    frames_received: int = 0
    frames_bad: int = 0
    safe_state_entries: int = 0
    fallback: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)
    pacing: PacingStats | None = None
    t: list[float] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float) if self.rows else np.zeros((0, 0))


UNIT_CHANNELS = {"pressure": "MPa", "pressure_measured": "MPa", "motor_pwm": "-",
                 "valve_pwm": "-", "motor_current": "A", "status": "-",
                 "pedal_angle": "deg"}
CONTROLLER_CHANNELS = {"pressure_ref": "MPa", "pressure_received": "MPa",
                       "motor_pwm_cmd": "-", "valve_pwm_cmd": "-", "safe_hold": "-"}


class UnitNode:
    """The simulated hydraulic unit on the bus."""

    def __init__(self, bus: can.BusABC, params: PlantParams | None = None,
                 plant: BenchPlant | None = None, pedal: PedalProfile | None = None,
                 initial_pressure_mpa: float = 0.0, control_period_s: float = 0.01,
                 timeout_periods: int = 3, fallback_s: float = 0.5, seed: int = 0,
                 log: str | None = None) -> None:
        self.bus = bus
        self.params = params if params is not None else PlantParams()
        self.plant: BenchPlant = plant if plant is not None else LibraryPlant(self.params)
        self.dt_s = self.plant.dt_s
        self.timeout_ticks = round(timeout_periods * control_period_s / self.dt_s)
        self.fallback_ticks = round(fallback_s / self.dt_s)
        self.pedal = pedal
        self.p0 = initial_pressure_mpa
        self.sensor = PressureSensor(self.params.sensor, self.dt_s, np.random.default_rng(seed))
        self.pedal_sensor = PedalAngleSensor(self.params.sensor, self.dt_s,
                                             np.random.default_rng(seed + 1000))
        self.log = MdfLog(log, UNIT_CHANNELS, "ehb bench: hydraulic unit") if log else None
        self.report = NodeReport()
        # load the compiled kernel now, not inside the first paced tick
        self.plant.reset(self.p0)
        self.plant.step(0.0, 0.0)

    def run(self, duration_s: float, stop: threading.Event | None = None,
            pacer: Pacer | None = None) -> NodeReport:
        rep = self.report
        pacer = _ready(self.bus, pacer, self.dt_s)
        status_tx = E2EProtector("UnitStatus")
        checker = E2EChecker(CTRL_ID)
        self.plant.reset(self.p0)
        y = self.p0
        um = uv = 0.0
        last_valid = 0
        good_in_row = 2
        armed = False           # no command seen yet: stay off, but that is no fault
        safe = False
        fault_since: int | None = None
        n = round(duration_s / self.dt_s)
        angle = 0.0
        bad_tick = -1
        for _ in range(n):
            if stop is not None and stop.is_set():
                break
            k = pacer.wait()
            t = k * self.dt_s
            # 1. commands from the bus
            while (msg := self.bus.recv(timeout=0.0)) is not None:
                if msg.arbitration_id != CTRL_ID:
                    continue
                verdict = checker.check(bytes(msg.data))
                rep.frames_received += 1
                if verdict == OK:
                    sig = decode(CTRL_ID, bytes(msg.data))
                    um = min(max(float(sig["MotorPwm"]), 0.0), 1.0)
                    uv = min(max(float(sig["ValvePwm"]), 0.0), 1.0)
                    last_valid = k
                    if not armed:
                        armed = True
                        rep.events.append((t, "first command: armed"))
                    good_in_row += 1
                    if sig["Mode"] == 1:
                        good_in_row = 0
                else:
                    rep.frames_bad += 1
                    good_in_row = 0
                    bad_tick = k
                    rep.events.append((t, f"bad command frame: {verdict}"))
            timed_out = armed and k - last_valid > self.timeout_ticks
            # a bad frame makes this tick safe even if good ones followed it
            want_safe = armed and (timed_out or good_in_row < 2 or bad_tick == k)
            if want_safe and not safe:
                safe = True
                rep.safe_state_entries += 1
                fault_since = k
                rep.events.append((t, "safe state: " + ("command timeout" if timed_out
                                                        else "bad or requested frame")))
            elif not want_safe and safe and not rep.fallback:
                safe = False
                fault_since = None
                rep.events.append((t, "safe state left"))
            if (safe and not rep.fallback and fault_since is not None
                    and k - fault_since >= self.fallback_ticks):
                rep.fallback = True
                rep.events.append((t, "hydraulic fallback: the fault persists"))
            am, av = (0.0, 0.0) if (safe or not armed) else (um, uv)
            # 2. the plant, one tick; 3. its sensors
            y_meas = self.sensor.sample(y, k)
            if self.pedal is not None:
                travel = float(self.pedal.travel(np.array([t]))[0])
                angle = self.pedal_sensor.sample(travel * self.pedal_sensor.deg_per_mm, k)
            status = (STATUS_FALLBACK if rep.fallback
                      else STATUS_SAFE if (safe or not armed) else STATUS_OK)
            current = float(getattr(self.plant, "current_a", 0.0))
            self.bus.send(status_tx.frame(Status=status, WheelPressure=min(max(y_meas, 0.0), 65.0),
                                          PedalAngle=min(max(angle, 0.0), 65.0),
                                          MotorCurrent=min(max(current, -327.0), 327.0)))
            rep.frames_sent += 1
            row = (y, y_meas, am, av, current, float(status), angle)
            rep.t.append(t)
            rep.rows.append(row)
            if self.log is not None:
                self.log.add(t, *row)
            y = self.plant.step(am, av)
        rep.pacing = pacer.stats()
        if self.log is not None:
            self.log.close()
        return rep


class ControllerNode:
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
        self.report = NodeReport()
        self.levant = LevantDifferentiator(LevantSettings(dt_s=self.dt_s))
        self.pedal_map = GaussianMap()

    def _reference(self, t: float, angle: float) -> float:
        m = self.maneuver
        if m.pedal is None:
            return float(m.reference(np.array([t]))[0])
        travel = float(travel_from_angle(angle, self.params.sensor.pedal_lever_mm))
        x, speed = self.levant.step(travel)
        update = getattr(self.controller, "update_pedal", None)
        if update is not None:
            update(x, speed)
        return self.pedal_map.scalar(x)

    def run(self, duration_s: float, stop: threading.Event | None = None,
            pacer: Pacer | None = None) -> NodeReport:
        rep = self.report
        pacer = _ready(self.bus, pacer, self.dt_s)
        tx = E2EProtector("CtrlCmd")
        checker = E2EChecker(STATUS_ID)
        self.controller.reset()
        self.levant.reset()
        y: float | None = None
        angle = 0.0
        last_valid = -10 ** 9
        holding = False
        n = round(duration_s / self.dt_s)
        for _ in range(n):
            if stop is not None and stop.is_set():
                break
            k = pacer.wait()
            t = k * self.dt_s
            latest: bytes | None = None
            while (msg := self.bus.recv(timeout=0.0)) is not None:
                if msg.arbitration_id != STATUS_ID:
                    continue
                data = bytes(msg.data)
                rep.frames_received += 1
                if checker.check(data) == OK:
                    latest = data
                else:
                    rep.frames_bad += 1
            if latest is not None:
                sig = decode(STATUS_ID, latest)
                y = float(sig["WheelPressure"])
                angle = float(sig["PedalAngle"])
                last_valid = k
            stale = y is None or k - last_valid > self.timeout_periods
            r = self._reference(t, angle)
            if stale:
                if not holding and y is not None:     # frames stopped (not: none yet)
                    rep.safe_state_entries += 1
                    rep.events.append((t, "safe hold: no pressure frames"))
                holding = True
                self.controller.reset()
                um = uv = 0.0
            else:
                if holding:
                    holding = False
                    rep.events.append((t, "pressure frames back"))
                cmd = self.controller.step(t, r, float(y) if y is not None else 0.0)
                um, uv = cmd.motor_pwm, cmd.valve_pwm
            self.bus.send(tx.frame(MotorPwm=um, ValvePwm=uv, Mode=0))
            rep.frames_sent += 1
            row = (r, math.nan if y is None else y, um, uv, float(holding))
            rep.t.append(t)
            rep.rows.append(row)
            if self.log is not None:
                self.log.add(t, *row)
        rep.pacing = pacer.stats()
        if self.log is not None:
            self.log.close()
        return rep


def _ready(bus: can.BusABC, pacer: Pacer | None, dt_s: float) -> Pacer:
    """Drop the frames queued before this part started (stale), start its pacer."""
    _drain(bus)
    pacer = pacer if pacer is not None else Pacer(dt_s)
    if not pacer.started:
        pacer.start()
    return pacer


def _drain(bus: can.BusABC) -> int:
    """Discard what is queued on ``bus``; the number of frames dropped."""
    n = 0
    while bus.recv(timeout=0.0) is not None:
        n += 1
    return n


def shared_start(*pacers: Pacer, lead_s: float = 0.05) -> None:
    """Put deadline 0 of all pacers at the same instant, ``lead_s`` from now."""
    import time

    t0 = time.monotonic_ns() + round(lead_s * 1e9)
    for p in pacers:
        p.start(t0)


def summary(unit: NodeReport, ctrl: NodeReport) -> dict[str, Any]:
    """The bench's counters and the unit's pacing (the 1 kHz side)."""
    pacing = unit.pacing.to_dict() if unit.pacing else {}
    out: dict[str, Any] = {k: pacing[k] for k in ("lateness_p50_us", "lateness_p99_us",
                                                  "lateness_max_us", "missed_deadlines")
                           if k in pacing}
    if ctrl.pacing is not None:
        out["controller_lateness_p99_us"] = ctrl.pacing.p99_us
        out["controller_missed_deadlines"] = ctrl.pacing.missed
    out.update({"frames_sent": unit.frames_sent + ctrl.frames_sent,
                "frames_bad": unit.frames_bad + ctrl.frames_bad,
                "safe_state_entries": unit.safe_state_entries + ctrl.safe_state_entries,
                "fallback": unit.fallback})
    return out
