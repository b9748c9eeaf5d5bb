"""Faults on the bench: injected in the unit by its tick, found and acted on over the bus.

Everything runs in lockstep (``ehb.rcp.run.run_lockstep``: unit tick ``k``, then the
controller's tick every 10 unit ticks), so each assertion is on a logged tick index or a
counter, never on wall-clock time. The expected ticks follow from the bench's order: a
reading made in unit tick ``k`` goes out in the status frame of tick ``k + 1``; the
controller's tick at unit tick ``10 j`` reads the frames sent up to then, and its command
frame acts at unit tick ``10 j + 1``. The fallback pressure is checked against the master
cylinder's force balance (docs/model.md §22, ``ehb.faults.fallback.MasterCylinder``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehb.cli import main
from ehb.faults import Fault, MasterCylinder
from ehb.faults.matrix import bench_unit_faults, driver_force, supervised
from ehb.params import PlantParams
from ehb.rcp.protocol import STATUS_FALLBACK, STATUS_OK, STATUS_SAFE
from ehb.rcp.run import run_lockstep
from ehb.sim.maneuvers import make_maneuver

STATUS_COL, MOTOR_COL, VALVE_COL = 5, 2, 3      # columns of the unit's log rows (nodes.py)


def _bench(kind: str, t_s: float, duration_s: float, arg: float | None = None):
    params = PlantParams()
    m = make_maneuver("step", duration_s)
    sup = supervised(None, params)
    fault = Fault(kind, t_s) if arg is None else Fault(kind, t_s, arg)
    plant, lost = bench_unit_faults([fault], m, params, seed=0, control_dt_s=sup.dt_s)
    bench = run_lockstep(m, sup, params, plant=plant, commands_lost_from_s=lost)
    return bench, sup, plant, m


def _tick_of(report, text: str) -> int:
    event = report.first(text)
    assert event is not None, f"no event {text!r} in {[e.text for e in report.events]}"
    return event.tick


def test_a_nan_reading_over_the_bus_sends_the_unit_safe_then_to_the_fallback() -> None:
    # sensor-nan from 0.305 s: the unit's reading of tick 305 is NaN, sent in the status
    # frame of tick 306 as "no valid reading"; the controller's tick at unit tick 310
    # finds it (range), commands PWM 0 with Mode 1, which acts at unit tick 311; the
    # fallback request follows 0.1 s later (controller tick at 410, acting at 411)
    bench, sup, plant, m = _bench("sensor-nan", 0.305, 0.9)
    assert sup.detection is not None and sup.detection[1] == "range"
    assert sup.detection[0] == pytest.approx(0.31)
    u = bench.unit.array()
    assert _tick_of(bench.unit, "safe state") == 311
    assert _tick_of(bench.unit, "hydraulic fallback: requested") == 411
    assert u[310, STATUS_COL] == STATUS_OK
    # the controller received "no valid reading" as NaN at its tick 31 (unit tick 310)
    c = bench.controller.array()
    assert np.isfinite(c[30, 1]) and math.isnan(c[31, 1])
    assert np.all(u[311:411, STATUS_COL] == STATUS_SAFE)
    assert np.all(u[411:, STATUS_COL] == STATUS_FALLBACK)
    assert np.all(u[311:, MOTOR_COL] == 0.0) and np.all(u[311:, VALVE_COL] == 0.0)
    assert bench.unit.safe_state_entries == 1 and bench.unit.fallback
    # in the fallback the plant takes the driver's foot: tick 411 on its own count
    assert plant.fallback_tick == 411
    # the wheel pressure settles at the master cylinder's for the driver's force
    force = driver_force(m)(m.duration_s)
    p_mc = MasterCylinder().pressure_mpa(force)
    assert u[-1, 0] == pytest.approx(p_mc, rel=0.01)


def test_a_lost_controller_trips_the_units_timeout_and_latches_the_fallback() -> None:
    # commands lost from 0.3 s (unit tick 300): the last command reached the unit at
    # tick 291 (sent at 290); the unit goes safe when more than 3 control periods (30
    # ticks) pass without one, at tick 322, and latches the fallback 0.5 s (500 ticks)
    # later, at 822; from then the wheels follow the driver's foot
    bench, sup, plant, m = _bench("controller-loss", 0.3, 1.2)
    assert _tick_of(bench.unit, "controller lost") == 300
    assert _tick_of(bench.unit, "safe state: command timeout") == 322
    assert _tick_of(bench.unit, "hydraulic fallback: the fault persists") == 822
    assert plant.fallback_tick == 822
    u = bench.unit.array()
    assert np.all(u[322:, MOTOR_COL] == 0.0)
    p_mc = MasterCylinder().pressure_mpa(driver_force(m)(m.duration_s))
    # safe state holds the pressure; the fallback then moves it to the master cylinder's
    assert abs(u[-1, 0] - p_mc) < 0.2 * abs(u[821, 0] - p_mc) + 1e-3


@pytest.mark.parametrize(("kind", "arg"), [("supply-sag", 8.0), ("brown-out", 0.05)])
def test_a_supply_fault_is_found_from_the_units_supply_frame(kind: str, arg: float) -> None:
    # the supply frame goes out every control period (unit ticks 0, 10, ...), carrying
    # the reading of the tick before: the one sent at tick 310 shows the fault of 0.305 s
    bench, sup, plant, m = _bench(kind, 0.305, 0.6, arg)
    assert sup.detection is not None and sup.detection[1] == "supply"
    assert sup.detection[0] == pytest.approx(0.31)
    assert _tick_of(bench.unit, "safe state") == 311
    u = bench.unit.array()
    assert u[309, 7] == (8.0 if kind == "supply-sag" else 0.0)   # the unit's logged supply


def test_without_faults_the_supervised_bench_stays_by_wire() -> None:
    # the same supervisor on the healthy unit: no detection, no request, no safe entry
    params = PlantParams()
    m = make_maneuver("step", 0.9)
    sup = supervised(None, params)
    bench = run_lockstep(m, sup, params)
    assert sup.detection is None and bench.unit.safe_state_entries == 0
    assert bench.controller.first("requested") is None
    assert not bench.unit.fallback


def test_rcp_run_fault_flag_in_lockstep_reports_the_ticks(capsys) -> None:
    rc = main(["rcp", "run", "--maneuver", "step", "--duration", "0.9", "--fault",
               "sensor-nan@0.305", "--supervise", "--lockstep", "--json"])
    assert rc == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["detection"]["detector"] == "range"
    assert out["detection"]["t_s"] == pytest.approx(0.31)
    assert out["unit_safe_tick"] == 311 and out["unit_fallback_tick"] == 411
    assert out["fallback"] is True


def test_unit_safety_latches_the_fallback_when_a_valid_frame_asks_for_it() -> None:
    # the state machine alone, tick by tick: armed at 0, a Mode 2 frame at tick 5 makes
    # tick 5 safe and latches the fallback in it; later good frames do not undo it
    from ehb.rcp.protocol import OK
    from ehb.rcp.safety import UnitSafety

    s = UnitSafety(timeout_ticks=30, fallback_ticks=500)
    for k in range(5):
        assert s.frame(k, OK)
        s.tick(k)
    assert s.status == STATUS_OK
    assert s.frame(5, OK, fallback_request=True)
    events = s.tick(5)
    assert "fallback requested by the controller" in events
    assert any(e.startswith("safe state") for e in events)
    assert "hydraulic fallback: requested" in events and s.status == STATUS_FALLBACK
    for k in range(6, 20):
        s.frame(k, OK)
        s.tick(k)
    assert s.status == STATUS_FALLBACK and not s.actuate and s.safe_entries == 1


def _realtime_child(conn) -> None:
    import os

    from ehb.rcp.pacing import RT_PRIORITY, make_realtime

    text = make_realtime(cpu=0)
    conn.send((text, os.sched_getscheduler(0) == os.SCHED_FIFO,
               os.sched_getparam(0).sched_priority == RT_PRIORITY, os.sched_getaffinity(0)))
    conn.close()


def test_make_realtime_reports_what_the_system_did() -> None:
    # in a forked child (never this test process): the one-line report says SCHED_FIFO
    # exactly when the scheduler is SCHED_FIFO at RT_PRIORITY, and the CPU when pinned
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_realtime_child, args=(there,))
    proc.start()
    text, fifo, prio, cpus = here.recv()
    proc.join(timeout=30)
    assert ("SCHED_FIFO 80" in text) == (fifo and prio)
    assert ("SCHED_FIFO refused" in text) == (not fifo)
    assert ("CPU 0," in text) == (cpus == {0})


@pytest.mark.parametrize("bad_tick", [120, 200, 300])
def test_one_bad_command_frame_is_a_short_safe_state_not_a_fault(bad_tick: int) -> None:
    # a corrupted command frame makes the unit safe for a few ticks (its E2E check); the
    # supervisor learns from the status frames that the unit drove nothing meanwhile, so
    # the motor's current, which then falls, is not taken for a motor fault (before:
    # a current alarm at the same tick, and the fallback latched until power-up)
    import can

    from ehb.rcp.protocol import CTRL_ID, E2EProtector

    params = PlantParams()
    sup = supervised(None, params)

    def inject(k: int, bus) -> None:
        if k == bad_tick:
            data = bytearray(E2EProtector("CtrlCmd").frame(MotorPwm=1.0, ValvePwm=0.0,
                                                           Mode=0).data)
            data[0] ^= 0xFF
            bus.send(can.Message(arbitration_id=CTRL_ID, data=bytes(data),
                                 is_extended_id=False))

    bench = run_lockstep(make_maneuver("step", 0.8), sup, params, before_tick=inject)
    assert _tick_of(bench.unit, "bad command frame") == bad_tick
    assert _tick_of(bench.unit, "safe state left") > bad_tick
    assert sup.detection is None and not bench.unit.fallback


def test_a_plant_that_reports_no_current_gives_no_current_alarm() -> None:
    # a user's plant returning only the pressure: its current travels as "no current"
    # (MotorCurrent's top raw value) and comes back as NaN, which the checks skip
    from ehb.plant import SensedPlant

    class PressureOnly:
        def __init__(self) -> None:
            self.inner = SensedPlant(PlantParams(), 0)
            self.dt_s = self.inner.dt_s

        def reset(self, pressure_mpa: float = 0.0) -> None:
            self.inner.reset(pressure_mpa)

        def step(self, motor_pwm: float, valve_pwm: float) -> float:
            return float(self.inner.step(motor_pwm, valve_pwm).pressure_mpa)

    params = PlantParams()
    sup = supervised(None, params)
    bench = run_lockstep(make_maneuver("step", 0.6), sup, params, plant=PressureOnly())
    assert sup.detection is None
    c = bench.controller
    assert c.first("requested") is None


def test_a_sensor_dropout_is_found_from_the_units_count_in_its_supply_frame() -> None:
    # no new pressure sample from unit tick 1500 (1.5 s of the slow release): the unit
    # counts its samples that repeat the one before; the supply frame of tick 1510
    # carries the count up to the reading of tick 1509 (10 >= 8 repeats, 9 samples), the
    # controller's tick at 1510 finds it, and its safe-state command acts at tick 1511
    params = PlantParams()
    m = make_maneuver("pedal-slow-release", 1.7)
    sup = supervised(None, params)
    plant, _ = bench_unit_faults([Fault("sensor-dropout", 1.5)], m, params, seed=0,
                                 control_dt_s=sup.dt_s)
    bench = run_lockstep(m, sup, params, plant=plant)
    assert sup.detection is not None and sup.detection[1] == "stuck"
    assert sup.detection[0] == pytest.approx(1.51)
    assert _tick_of(bench.unit, "safe state") == 1511
    u = bench.unit.array()
    # the held reading, as logged: row k shows the reading of tick k - 1
    assert np.all(u[1501:1551, 1] == u[1500, 1]) and u[1500, 1] != u[1499, 1]


def test_a_valve_driver_stuck_on_is_found_from_the_units_drive_feedback() -> None:
    # valve 6 driven full on from unit tick 305 while the controller commands it off; the
    # duty latches at the carrier's next start (20 ticks: tick 320), so the coil is on
    # from tick 320; the unit counts each such tick, its supply frame of tick 330
    # carries the count, the controller's tick at 330 finds it and asks for the fallback
    # at once (the stuck valve stays open whatever the safe state commands; only the
    # fallback's valves 1, 3, 5 cut it off): the request acts at tick 331
    bench, sup, plant, m = _bench("valve-stuck-open", 0.305, 0.6)
    assert sup.detection is not None and sup.detection[1] == "valve-drive"
    assert sup.detection[0] == pytest.approx(0.33)
    assert _tick_of(bench.unit, "hydraulic fallback: requested") == 331
    assert plant.fallback_tick == 331
