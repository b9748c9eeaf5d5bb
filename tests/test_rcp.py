"""The RCP bench: protocol, pacing, bench against simulation, faults, two processes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np
import pytest

from ehb.ident.data import read_dataset
from ehb.params import PlantParams
from ehb.rcp.nodes import ControllerNode, UnitNode, shared_start
from ehb.rcp.pacing import NoGC, Pacer
from ehb.rcp.protocol import (
    CTRL_ID,
    OK,
    REPEATED,
    WRONG_CRC,
    WRONG_SEQUENCE,
    E2EChecker,
    E2EProtector,
    crc8_sae_j1850,
    database,
    decode,
)
from ehb.rcp.run import run_in_process
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import make_controller


def test_crc8_check_value() -> None:
    # AUTOSAR SWS CRC library, CRC-8 SAE J1850: check value 0x4B for "123456789"
    assert crc8_sae_j1850(b"123456789") == 0x4B


def test_dbc_round_trip_and_e2e() -> None:
    db = database()
    assert {m.name for m in db.messages} == {"CtrlCmd", "UnitStatus"}
    tx = E2EProtector("CtrlCmd")
    f1 = tx.frame(MotorPwm=0.4321, ValvePwm=0.1, Mode=0)
    sig = decode(CTRL_ID, bytes(f1.data))
    assert sig["MotorPwm"] == pytest.approx(0.4321, abs=1e-4)
    rx = E2EChecker(CTRL_ID)
    assert rx.check(bytes(f1.data)) == OK
    assert rx.check(bytes(f1.data)) == REPEATED                 # stale counter
    tx.frame(MotorPwm=0.4, ValvePwm=0.0, Mode=0)                # one frame lost
    assert rx.check(bytes(tx.frame(MotorPwm=0.4, ValvePwm=0.0, Mode=0).data)) == WRONG_SEQUENCE
    bad = bytearray(tx.frame(MotorPwm=0.4, ValvePwm=0.0, Mode=0).data)
    bad[3] ^= 0x01                                              # one bit flipped
    assert rx.check(bytes(bad)) == WRONG_CRC


def test_pacer_keeps_to_the_grid() -> None:
    p = Pacer(1e-3)
    p.start()
    t0 = time.monotonic()
    for _ in range(300):
        p.wait()
    elapsed = time.monotonic() - t0
    # 300 deadlines one period apart, from one period after start: no drift
    assert abs(elapsed - 0.300) < 0.005
    s = p.stats()
    assert s.ticks == 300 and s.p50_us < 1000


def test_bench_matches_simulation(params: PlantParams) -> None:
    # the same controller on the same maneuver: bench and ehb simulate agree
    # within bus latency (a command takes effect at the next 1 ms tick) and jitter
    m = make_maneuver("step", duration_s=1.5)
    bench = run_in_process(m, make_controller("gpc-dz", params), params)
    sim = simulate(m, make_controller("gpc-dz", params), params)
    n = min(bench.result.t.size, sim.t.size)
    rms = float(np.sqrt(np.mean((bench.result.pressure[:n] - sim.pressure[:n]) ** 2)))
    assert rms < 0.1
    s = bench.summary()
    assert s["frames_bad"] == 0 and s["safe_state_entries"] == 0
    assert s["frames_sent"] > 1500


def _nodes(params, maneuver, unit_s, ctrl_s, inject=None, log=None, wrap_ctrl_bus=None):
    """Unit and controller in threads on a fresh virtual bus; an optional injector,
    and an optional wrapper around the controller's bus (``wrap(bus, pacer)``)."""
    channel = f"t-{uuid.uuid4().hex[:8]}"
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
             for _ in range(3)]
    pu, pc = Pacer(1e-3), Pacer(0.01)
    ctrl_bus = buses[1] if wrap_ctrl_bus is None else wrap_ctrl_bus(buses[1], pc)
    unit = UnitNode(buses[0], params, control_period_s=0.01, log=log)
    ctrl = ControllerNode(ctrl_bus, make_controller("pid", params), maneuver, params)
    th = [threading.Thread(target=unit.run, args=(unit_s, None, pu)),
          threading.Thread(target=ctrl.run, args=(ctrl_s, None, pc))]
    if inject is not None:
        th.append(threading.Thread(target=inject, args=(buses[2], pu)))
    with NoGC():
        shared_start(pu, pc)
        for x in th:
            x.start()
        for x in th:
            x.join()
    for b in buses:
        b.shutdown()
    return unit.report, ctrl.report


def _first(events, text):
    return next((t for t, e in events if text in e), None)


def test_corrupted_crc_sends_the_unit_safe(params: PlantParams) -> None:
    sent = []

    def inject(bus, pacer):
        while pacer.now_s() < 0.5:
            time.sleep(0.001)
        f = E2EProtector("CtrlCmd").frame(MotorPwm=1.0, ValvePwm=0.0, Mode=0)
        data = bytearray(f.data)
        data[0] ^= 0xFF
        sent.append(pacer.now_s())
        bus.send(can.Message(arbitration_id=CTRL_ID, data=bytes(data), is_extended_id=False))

    unit, _ = _nodes(params, make_maneuver("step", duration_s=1.0), 1.0, 1.05, inject)
    t_safe = _first(unit.events, "safe state: bad")
    # safe at the first tick after the frame arrived (1 ms ticks, plus jitter)
    assert t_safe is not None and sent[0] - 0.001 <= t_safe <= sent[0] + 0.003
    assert unit.frames_bad >= 1 and unit.safe_state_entries >= 1
    assert _first(unit.events, "safe state left") is not None        # recovered


def test_stale_counter_sends_the_unit_safe(params: PlantParams) -> None:
    def inject(bus, pacer):
        # a replayed frame from another sender restarting its counter at 0 while
        # the controller's counter runs: repeated or out-of-sequence counters
        tx = E2EProtector("CtrlCmd")
        while pacer.now_s() < 0.4:
            time.sleep(0.001)
        sent.append(pacer.now_s())
        for _ in range(3):
            bus.send(tx.frame(MotorPwm=1.0, ValvePwm=0.0, Mode=0))

    sent: list[float] = []
    unit, _ = _nodes(params, make_maneuver("step", duration_s=0.8), 0.8, 0.85, inject)
    t_safe = _first(unit.events, "safe state: bad")
    assert t_safe is not None and sent[0] - 0.001 <= t_safe <= sent[0] + 0.003
    assert unit.frames_bad >= 1


class DroppingBus:
    """A bus whose ``send`` loses the frames sent in [t0, t1) of its pacer's time."""

    def __init__(self, bus, clock, t0: float, t1: float) -> None:
        self.bus, self.clock, self.t0, self.t1 = bus, clock, t0, t1
        self.dropped = 0

    def send(self, msg) -> None:
        if self.t0 <= self.clock() < self.t1:
            self.dropped += 1
            return
        self.bus.send(msg)

    def recv(self, timeout=None):
        return self.bus.recv(timeout=timeout)


def test_dropped_command_frames_send_the_unit_safe(params: PlantParams) -> None:
    # two command frames lost on the wire (20 ms, less than the 30 ms timeout):
    # the next frame's counter has skipped, and that alone makes the unit safe
    lossy: list[DroppingBus] = []

    def wrap(bus, pacer):
        lossy.append(DroppingBus(bus, pacer.now_s, 0.495, 0.515))
        return lossy[0]

    unit, _ = _nodes(params, make_maneuver("step", duration_s=1.0), 1.0, 1.05,
                     wrap_ctrl_bus=wrap)
    assert lossy[0].dropped == 2
    t_bad = _first(unit.events, "bad command frame: wrong_sequence")
    t_safe = _first(unit.events, "safe state: bad")
    assert t_bad is not None and 0.52 - 1e-9 <= t_bad <= 0.52 + 0.003   # the next frame
    assert t_safe == t_bad
    assert _first(unit.events, "command timeout") is None


def test_controller_killed_mid_run(params: PlantParams, tmp_path) -> None:
    # the controller stops at 0.4 s: the unit is safe within 3 control periods
    # (30 ms, plus a tick), latches the fallback 0.5 s later, and the log shows it
    log = tmp_path / "unit.mf4"
    unit, ctrl = _nodes(params, make_maneuver("step", duration_s=1.2), 1.2, 0.4, log=str(log))
    t_safe = _first(unit.events, "command timeout")
    assert t_safe is not None and 0.4 < t_safe <= 0.4 + 0.030 + 0.002
    t_fb = _first(unit.events, "fallback")
    assert t_fb is not None and t_fb == pytest.approx(t_safe + 0.5, abs=0.002)
    status = np.array(unit.rows)[:, 5]
    motor = np.array(unit.rows)[:, 2]
    after = np.array(unit.t) > t_safe
    assert np.all(motor[after] == 0.0) and np.all(status[after] >= 1)
    ds = read_dataset(log, {"pressure": "pressure_measured"})   # ehb identify reads the log
    assert len(ds) == len(unit.t) and np.max(ds.pressure) > 1.0


def test_controller_holds_safe_without_pressure_frames(params: PlantParams) -> None:
    # no unit on the bus: the controller never sees a pressure frame and holds 0
    channel = f"t-{uuid.uuid4().hex[:8]}"
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    spy = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    ctrl = ControllerNode(bus, make_controller("pid", params), make_maneuver("step"), params)
    rep = ctrl.run(0.2)
    assert rep.safe_state_entries == 0          # none received yet: no fault, just off
    frames = []
    while (m := spy.recv(timeout=0.0)) is not None:
        frames.append(decode(CTRL_ID, bytes(m.data)))
    bus.shutdown()
    spy.shutdown()
    assert frames and all(f["MotorPwm"] == 0.0 and f["ValvePwm"] == 0.0 for f in frames)
    # and when the unit stops at 0.3 s, the controller holds 0 within 3 periods
    _, crep = _nodes(params, make_maneuver("step", duration_s=0.6), 0.3, 0.6)
    # (on a loaded machine a thread stall can cause an earlier, real, hold too)
    t_hold = next((t for t, e in crep.events if "safe hold" in e and t > 0.3), None)
    assert crep.safe_state_entries >= 1 and t_hold is not None and t_hold <= 0.35
    rows = np.array(crep.rows)
    after = np.array(crep.t) > t_hold
    assert np.all(rows[after, 2] == 0.0) and np.all(rows[after, 3] == 0.0)


def test_cli_rcp_run_json(capsys) -> None:
    from ehb.cli import main

    assert main(["rcp", "run", "--controller", "gpc-dz", "--maneuver", "step", "--duration",
                 "1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("overshoot_mpa", "rms_error_mpa", "motor_starts", "lateness_p50_us",
                "lateness_p99_us", "lateness_max_us", "missed_deadlines", "frames_sent",
                "frames_bad", "safe_state_entries"):
        assert key in out, key
    assert out["frames_bad"] == 0 and out["safe_state_entries"] == 0


def _can_unshare() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    r = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    return r.returncode == 0


def test_two_processes_over_udp_multicast_in_a_private_netns(tmp_path) -> None:
    if not _can_unshare():
        pytest.skip("unshare -n is not permitted here (needs root or user namespaces); "
                    "the cross-process bench test needs a private network namespace")
    py = sys.executable
    group = "239.74.163.2"
    script = (
        "set -e; ip link set lo up; ip route add 239.0.0.0/8 dev lo; "
        f"{py} -m ehb.cli rcp plant --interface udp_multicast --channel {group} "
        f"--duration 3.5 > {tmp_path}/plant.json & "
        "sleep 0.3; "
        f"{py} -m ehb.cli rcp controller --interface udp_multicast --channel {group} "
        f"--controller gpc-dz --maneuver step --duration 1.5 > {tmp_path}/ctrl.json; "
        "wait")
    subprocess.run(["unshare", "-n", "sh", "-c", script], check=True, timeout=120)
    plant = json.loads((tmp_path / "plant.json").read_text())
    ctrl = json.loads((tmp_path / "ctrl.json").read_text())
    assert ctrl["frames_received"] > 500 and ctrl["frames_bad"] == 0
    assert plant["frames_received"] >= 100 and plant["frames_bad"] == 0
    assert any("armed" in e for e in plant["events"])
    assert plant["final_pressure_mpa"] == pytest.approx(8.0, rel=0.05)
    # the controller exited: the unit went safe on the timeout, then to fallback
    assert any("command timeout" in e for e in plant["events"])
    assert plant["fallback"] is True


def test_pedal_maneuver_over_the_bus(params: PlantParams) -> None:
    # the unit sends the pedal angle; the controller derives the reference
    # through eq 21, the Levant differentiator and eq 22, as in ehb simulate
    from ehb.pedal.reference import GaussianMap

    m = make_maneuver("pedal-slow-apply", duration_s=3.0)
    bench = run_in_process(m, make_controller("gpc-dz", params), params)
    r = bench.result
    assert m.pedal is not None
    ideal = GaussianMap()(m.pedal.travel(r.t))
    assert np.max(np.abs(r.pressure_ref - ideal)) < 0.3
    sim = simulate(m, make_controller("gpc-dz", params), params)
    n = min(sim.t.size, r.t.size)
    assert np.sqrt(np.mean((sim.pressure[:n] - r.pressure[:n]) ** 2)) < 0.1
