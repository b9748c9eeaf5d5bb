"""The RCP bench: protocol, pacing, bench against simulation, faults, two processes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
import uuid

import can
import numpy as np
import pytest

from ehb.ident.data import read_dataset
from ehb.params import PlantParams
from ehb.pedal.chain import pedal_angle_sensor
from ehb.rcp.nodes import ControllerNode
from ehb.rcp.pacing import Pacer
from ehb.rcp.protocol import (
    CTRL_ID,
    OK,
    REPEATED,
    STATUS_FALLBACK,
    STATUS_OK,
    STATUS_SAFE,
    WRONG_CRC,
    WRONG_SEQUENCE,
    E2EChecker,
    E2EProtector,
    crc8_sae_j1850,
    database,
    decode,
)
from ehb.rcp.run import run_in_process, run_lockstep
from ehb.rcp.safety import UnitSafety
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import make_controller


def test_crc8_check_value() -> None:
    # AUTOSAR SWS CRC library, CRC-8 SAE J1850: check value 0x4B for "123456789"
    assert crc8_sae_j1850(b"123456789") == 0x4B


def test_dbc_round_trip_and_e2e() -> None:
    db = database()
    assert {m.name for m in db.messages} == {"CtrlCmd", "UnitStatus", "UnitSupply"}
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


class FakeClock:
    """A monotonic clock in ns that moves only when the pacer sleeps or reads it."""

    def __init__(self, tick_ns: int = 1_000) -> None:
        self.now = 0
        self.tick_ns = tick_ns
        self.stall: dict[int, int] = {}      # wait index -> extra ns the thread loses

    def __call__(self) -> int:
        self.now += self.tick_ns             # every read costs a little time
        return self.now

    def sleep_until(self, target_ns: int) -> None:
        self.now = max(self.now, target_ns)


def test_pacer_keeps_to_the_grid_without_drift() -> None:
    clock = FakeClock()
    p = Pacer(1e-3, clock_ns=clock, sleep_until_ns=clock.sleep_until)
    p.start(0)
    ticks = []
    for i in range(300):
        if i == 100:
            clock.now += 5_500_000           # the thread stalls 5.5 ms before tick 100
        ticks.append(p.wait())
    # every deadline k * 1 ms is waited for, in order: a late tick is never skipped
    assert ticks == list(range(300))
    late = np.array(p._late) / 1e3
    # the stall ends 4.5 ms past deadline 100: ticks 100..104 run at once, each 1 ms
    # less late than the one before, and tick 105 is back on the grid: no drift
    assert np.allclose(late[100:105], [4500, 3500, 2500, 1500, 500], atol=10.0)
    assert np.all(late[105:] < 10.0) and np.all(late[:100] < 10.0)
    s = p.stats()
    assert s.ticks == 300 and s.missed == 4          # 100..103 started > 1 period late


def test_pacer_never_wakes_before_its_deadline() -> None:
    # on the real clock: 50 ticks of 1 ms take at least 49 ms (never early; a
    # loaded machine may take longer, which this test does not bound)
    p = Pacer(1e-3)
    p.start()
    t0 = time.monotonic_ns()
    assert [p.wait() for _ in range(50)] == list(range(50))
    assert time.monotonic_ns() - t0 >= 49_000_000
    assert p.stats().ticks == 50 and min(p._late) >= 0


# -- the unit's safety logic, tick by tick (ehb.rcp.safety) ----------------------------

def _safety() -> UnitSafety:
    return UnitSafety(timeout_ticks=30, fallback_ticks=500)


def test_safety_stays_off_and_unfaulted_until_the_first_command() -> None:
    s = _safety()
    for k in range(100):
        assert s.tick(k) == []
    assert not s.actuate and s.status == STATUS_SAFE and s.safe_entries == 0
    assert s.frame(100, OK)
    assert s.tick(100) == ["first command: armed"] and s.actuate and s.status == STATUS_OK


def test_safety_bad_frame_is_safe_at_its_own_tick_and_left_after_two_good() -> None:
    s = _safety()
    s.frame(0, OK)
    s.tick(0)
    assert not s.frame(10, WRONG_CRC)
    s.frame(10, OK)                              # a good frame later in the same tick
    assert s.tick(10) == ["bad command frame: wrong_crc", "safe state: bad or requested frame"]
    assert not s.actuate and s.safe_entries == 1
    assert s.good_in_row == 1                    # the good frame after the bad one
    s.frame(20, OK)
    assert s.tick(20) == ["safe state left"] and s.actuate


def test_safety_requested_safe_state() -> None:
    s = _safety()
    s.frame(0, OK)
    s.tick(0)
    s.frame(10, OK, safe_request=True)
    assert "safe state: bad or requested frame" in s.tick(10) and not s.actuate


def test_safety_timeout_after_exactly_timeout_ticks_and_fallback_latches() -> None:
    s = _safety()
    s.frame(0, OK)
    s.tick(0)
    for k in range(1, 31):
        assert s.tick(k) == [], k                # 30 ticks without a frame: still fine
    assert s.tick(31) == ["safe state: command timeout"]
    for k in range(32, 531):
        assert s.tick(k) == []
    assert s.tick(531) == ["hydraulic fallback: the fault persists"]
    s.frame(540, OK)
    s.frame(550, OK)
    s.tick(550)
    assert s.fallback and s.status == STATUS_FALLBACK and not s.actuate   # latched


# -- the nodes in lockstep: faults by tick, effects asserted by tick ---------------------

def test_bench_matches_simulation(params: PlantParams) -> None:
    # the same controller on the same maneuver: bench and ehb simulate agree
    # within the bus latency (a command takes effect at the unit's next 1 ms tick)
    m = make_maneuver("step", duration_s=1.5)
    bench = run_lockstep(m, make_controller("gpc-dz", params), params)
    sim = simulate(m, make_controller("gpc-dz", params), params)
    n = min(bench.result.t.size, sim.t.size)
    rms = float(np.sqrt(np.mean((bench.result.pressure[:n] - sim.pressure[:n]) ** 2)))
    assert rms < 0.05
    s = bench.summary()
    assert s["frames_bad"] == 0 and s["safe_state_entries"] == 0
    # a status frame every unit tick, a supply frame every control period (ehb_bench.dbc)
    assert bench.unit.frames_sent == 1500 + 150 and bench.controller.frames_sent == 150


def test_real_time_run_keeps_every_tick(params: PlantParams) -> None:
    # in real time (two paced threads) the unit runs every one of its 500 ticks, late
    # or not, and sends one status frame each (and a supply frame every control period);
    # no frame on the bus fails its check
    m = make_maneuver("step", duration_s=0.5)
    bench = run_in_process(m, make_controller("pid", params), params)
    assert bench.unit.frames_sent == 500 + 50 and bench.unit.pacing is not None
    assert bench.unit.pacing.ticks == 500
    assert bench.result.t.size == 500 and np.allclose(np.diff(bench.result.t), 1e-3)
    assert bench.unit.frames_bad == 0 and bench.controller.frames_bad == 0
    assert bench.unit.first("first command: armed") is not None


def _echo_count(channel: str, n: int, conn) -> None:
    bus = can.Bus(interface="ehb_local", channel=channel)
    conn.send("ready")
    got = []
    while len(got) < n:
        m = bus.recv(timeout=10.0)
        if m is None:
            break
        got.append(int.from_bytes(bytes(m.data), "little"))
    conn.send(got)
    bus.shutdown()


def test_local_bus_crosses_processes_in_order() -> None:
    # the ehb_local interface (python-can plug-in): every frame one process sends
    # reaches the other, in order, whatever the machine's load
    import multiprocessing as mp

    channel = f"t-{uuid.uuid4().hex[:8]}"
    here, there = mp.get_context("fork").Pipe()
    proc = mp.get_context("fork").Process(target=_echo_count, args=(channel, 200, there))
    proc.start()
    assert here.recv() == "ready"
    bus = can.Bus(interface="ehb_local", channel=channel)
    for i in range(200):
        bus.send(can.Message(arbitration_id=0x200, data=i.to_bytes(8, "little"),
                             is_extended_id=False))
    got = here.recv()
    proc.join(timeout=20)
    bus.shutdown()
    assert got == list(range(200))


def test_two_processes_on_the_local_bus(params: PlantParams) -> None:
    # the default of ehb rcp run: unit and controller in two processes; every tick of
    # both parts runs and sends its frame, no frame fails its check, and a safe-state
    # entry can only come from a stall past the 30 ms timeout, which the pacing shows
    from ehb.rcp.run import run_in_processes

    m = make_maneuver("step", duration_s=1.0)
    bench = run_in_processes(m, make_controller("pid", params), params)
    assert bench.unit.frames_sent == 1000 + 100 and bench.unit.pacing.ticks == 1000
    assert bench.controller.frames_sent == 100
    assert bench.unit.frames_bad == 0 and bench.controller.frames_bad == 0
    late = max(bench.unit.pacing.max_us, bench.controller.pacing.max_us)
    if bench.unit.first("first command: armed") is None:
        # no command crossed: only possible when one part was held off the CPU for
        # longer than the other part's whole run (it drops what queued before it ran)
        assert late > 500_000, (bench.unit.frames_received, late)
    elif bench.unit.safe_state_entries:
        assert late > 20_000, bench.unit.events


def _tick(rep, text):
    e = rep.first(text)
    return None if e is None else e.tick


def test_corrupted_crc_sends_the_unit_safe(params: PlantParams) -> None:
    def inject(k, bus):
        if k == 500:
            f = E2EProtector("CtrlCmd").frame(MotorPwm=1.0, ValvePwm=0.0, Mode=0)
            data = bytearray(f.data)
            data[0] ^= 0xFF
            bus.send(can.Message(arbitration_id=CTRL_ID, data=bytes(data), is_extended_id=False))

    run = run_lockstep(make_maneuver("step", duration_s=1.0), make_controller("pid", params),
                       params, before_tick=inject)
    unit = run.unit
    assert _tick(unit, "bad command frame: wrong_crc") == 500
    assert _tick(unit, "safe state: bad") == 500          # safe at the tick it arrived
    # the controller's frames reach the unit at ticks 10j + 1: two good ones in a row
    assert _tick(unit, "safe state left") == 511
    assert unit.frames_bad == 1 and unit.safe_state_entries == 1
    rows = unit.array()
    assert np.all(rows[500:511, 5] == STATUS_SAFE) and np.all(rows[500:511, 2:4] == 0.0)
    assert rows[499, 5] == STATUS_OK and rows[511, 5] == STATUS_OK


def test_stale_counter_sends_the_unit_safe(params: PlantParams) -> None:
    # a replayed frame from another sender restarting its counter at 0 while the
    # controller's counter runs: out-of-sequence, then the controller's own is too
    def inject(k, bus):
        if k == 400:
            tx = E2EProtector("CtrlCmd")
            for _ in range(3):
                bus.send(tx.frame(MotorPwm=1.0, ValvePwm=0.0, Mode=0))

    run = run_lockstep(make_maneuver("step", duration_s=0.8), make_controller("pid", params),
                       params, before_tick=inject)
    assert _tick(run.unit, "bad command frame: wrong_sequence") == 400
    assert _tick(run.unit, "safe state: bad") == 400
    assert run.unit.frames_bad == 2           # the replay's first frame, the next own one


class DroppingBus:
    """A bus whose ``send`` loses the frames with the given send indices."""

    def __init__(self, bus, lose: set[int]) -> None:
        self.bus, self.lose = bus, lose
        self.sent = 0
        self.dropped = 0

    def send(self, msg) -> None:
        i, self.sent = self.sent, self.sent + 1
        if i in self.lose:
            self.dropped += 1
            return
        self.bus.send(msg)

    def recv(self, timeout=None):
        return self.bus.recv(timeout=timeout)


def test_dropped_command_frames_send_the_unit_safe(params: PlantParams) -> None:
    # the command frames of controller ticks 50 and 51 are lost on the wire (20 ms,
    # less than the 30 ms timeout): the next frame's counter has skipped, and that
    # alone makes the unit safe, at the tick it arrives (controller tick 52 -> 521)
    lossy: list[DroppingBus] = []

    def wrap(bus):
        lossy.append(DroppingBus(bus, {50, 51}))
        return lossy[0]

    run = run_lockstep(make_maneuver("step", duration_s=1.0), make_controller("pid", params),
                       params, wrap_controller_bus=wrap)
    assert lossy[0].dropped == 2
    assert _tick(run.unit, "bad command frame: wrong_sequence") == 521
    assert _tick(run.unit, "safe state: bad") == 521
    assert _tick(run.unit, "command timeout") is None


def test_controller_killed_mid_run(params: PlantParams, tmp_path) -> None:
    # the controller's last tick is 39 (its frame reaches the unit at tick 391):
    # the unit is safe when 30 more ticks passed without a command (tick 422),
    # latches the fallback 500 ticks later, and the log shows it
    log = tmp_path / "unit.mf4"
    run = run_lockstep(make_maneuver("step", duration_s=1.2), make_controller("pid", params),
                       params, controller_ticks=40, unit_log=str(log))
    unit = run.unit
    assert _tick(unit, "safe state: command timeout") == 422
    assert _tick(unit, "hydraulic fallback") == 922
    rows = unit.array()
    assert np.all(rows[422:, 2] == 0.0) and np.all(rows[422:, 5] >= STATUS_SAFE)
    assert np.all(rows[922:, 5] == STATUS_FALLBACK) and rows[421, 5] == 0
    ds = read_dataset(log, {"pressure": "pressure_measured"})   # ehb identify reads the log
    assert len(ds) == 1200 and np.max(ds.pressure) > 1.0


def test_controller_holds_safe_without_pressure_frames(params: PlantParams) -> None:
    # no unit on the bus: the controller never sees a pressure frame and holds 0
    channel = f"t-{uuid.uuid4().hex[:8]}"
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    spy = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    ctrl = ControllerNode(bus, make_controller("pid", params), make_maneuver("step"), params)
    for k in range(20):
        ctrl.tick(k)
    assert ctrl.report.safe_state_entries == 0      # none received yet: no fault, just off
    frames = []
    while (m := spy.recv(timeout=0.0)) is not None:
        frames.append(decode(CTRL_ID, bytes(m.data)))
    bus.shutdown()
    spy.shutdown()
    assert len(frames) == 20
    assert all(f["MotorPwm"] == 0.0 and f["ValvePwm"] == 0.0 for f in frames)
    # the unit's last tick is 299: the controller's tick 30 reads its frames, tick 34
    # is the fourth without one (more than 3 periods): it holds 0 from there
    run = run_lockstep(make_maneuver("step", duration_s=0.6), make_controller("pid", params),
                       params, unit_ticks=300, controller_ticks=60)
    crep = run.controller
    assert _tick(crep, "safe hold") == 34 and crep.safe_state_entries == 1
    rows = crep.array()
    assert np.all(rows[34:, 2] == 0.0) and np.all(rows[34:, 3] == 0.0)
    assert rows[33, 4] == 0.0 and np.all(rows[34:, 4] == 1.0)      # the safe_hold flag


def test_user_plant_on_the_unit_side(params: PlantParams) -> None:
    # any PlantLike takes the unit's side: a plant that only returns a float reading
    class Tank:
        dt_s = 1e-3

        def reset(self, pressure_mpa: float = 0.0) -> None:
            self.p = pressure_mpa

        def step(self, motor_pwm: float, valve_pwm: float) -> float:
            self.p += self.dt_s * (20.0 * motor_pwm - 5.0 * valve_pwm * self.p)
            return self.p

    run = run_lockstep(make_maneuver("step", duration_s=1.0), make_controller("pid", params),
                       params, plant=Tank())
    assert run.result.pressure[-1] == pytest.approx(8.0, abs=0.3)
    assert np.all(np.isnan(run.result.motor_current[1:]))    # the plant reports none


def test_cli_rcp_run_json(capsys) -> None:
    from ehb.cli import main

    assert main(["rcp", "run", "--controller", "gpc-dz", "--maneuver", "step", "--duration",
                 "1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("overshoot_mpa", "rms_error_mpa", "motor_starts", "lateness_p50_us",
                "lateness_p99_us", "lateness_max_us", "missed_deadlines", "frames_sent",
                "frames_bad", "safe_state_entries"):
        assert key in out, key
    # real time, two threads: no frame ever fails its check; a safe-state entry can
    # only come from a stall longer than the 30 ms timeout, which the pacing shows
    assert out["frames_bad"] == 0
    if out["safe_state_entries"]:
        stall_us = max(out["lateness_max_us"], out["controller_lateness_max_us"])
        assert stall_us > 20_000, out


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
        f"--duration 9 > {tmp_path}/plant.json & "
        f"{py} -m ehb.cli rcp controller --interface udp_multicast --channel {group} "
        f"--controller gpc-dz --maneuver step --duration 2.5 > {tmp_path}/ctrl.json; "
        "wait")
    # no ordering by sleeps: the plant runs 9 s, long enough for the controller to
    # start (it identifies its models first, a few seconds), run 2.5 s and stop, and
    # for the unit to time out and latch its fallback 0.5 s later, even when loaded;
    # until the first status frame the controller just holds both PWM at 0
    subprocess.run(["unshare", "-n", "sh", "-c", script], check=True, timeout=120)
    plant = json.loads((tmp_path / "plant.json").read_text())
    ctrl = json.loads((tmp_path / "ctrl.json").read_text())
    assert ctrl["frames_received"] > 500 and ctrl["frames_bad"] == 0
    assert plant["frames_received"] >= 100 and plant["frames_bad"] == 0
    assert any("armed" in e for e in plant["events"])
    # the loop was closed over the bus: the step's 8 MPa was reached (the final value
    # is lower: the unit holds in fallback and the wheel leaks, tau = 2 min); how far
    # past it depends on how long a loaded machine stalls the controller's process
    # with the motor on (8.7 MPa seen with two test suites on the 2 cores)
    assert 0.95 * 8.0 <= plant["max_pressure_mpa"] < 1.5 * 8.0
    assert 0.9 * plant["max_pressure_mpa"] < plant["final_pressure_mpa"]
    # the controller exited: the unit went safe on the timeout, then to fallback
    assert any("command timeout" in e for e in plant["events"])
    assert plant["fallback"] is True


def test_pedal_maneuver_over_the_bus(params: PlantParams) -> None:
    # the unit sends the pedal angle; the controller derives the reference through
    # the same PedalChain as ehb simulate (eq 21, Levant differentiator, play, eq 22)
    m = make_maneuver("pedal-slow-apply", duration_s=3.0)
    bench = run_lockstep(m, make_controller("gpc-dz", params), params)
    sim = simulate(m, make_controller("gpc-dz", params), params)
    r = bench.result
    n = min(sim.t.size, r.t.size)
    # one chain: the same pedal record gives the same reference, up to the angle's
    # 0.001 deg resolution on the bus (ehb_bench.dbc) and the one-tick bus delay
    assert np.max(np.abs(sim.pressure_ref[1:n] - r.pressure_ref[1:n])) < 0.02
    assert np.sqrt(np.mean((sim.pressure[:n] - r.pressure[:n]) ** 2)) < 0.05


def test_pedal_chain_is_the_one_the_bench_steps(params: PlantParams) -> None:
    # the controller node's chain, fed the simulation's angle samples, gives the
    # simulation's reference exactly
    m = make_maneuver("pedal-fast-apply")
    sim = simulate(m, make_controller("pid", params), params)
    node = ControllerNode(can.Bus(interface="virtual", channel="t-chain"),
                          make_controller("pid", params), m, params)
    sens = pedal_angle_sensor(params.sensor, sim.dt_s, seed=0)
    angles = sens.measure_travel(m.pedal.travel(sim.t))[::sens.every]
    refs = [node.pedal_chain.step(float(a))[1] for a in angles]
    node.bus.shutdown()
    assert np.array_equal(np.array(refs), sim.pressure_ref[::sens.every])
