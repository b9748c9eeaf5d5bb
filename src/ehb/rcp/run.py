"""Running the bench: both parts in one process, in real time or in lockstep.

``run_in_processes`` starts the unit and the controller as two processes on
the machine-local python-can bus ``ehb_local`` (``ehb.rcp.localbus``), each
paced on its own absolute deadlines from one shared start on the system-wide
monotonic clock, so neither waits for the other's interpreter lock; it returns
the run as a ``SimResult`` (so the same metrics as ``ehb simulate`` apply)
with the bench's counters and pacing. ``run_in_process`` does the same with
two threads of one process on a ``virtual`` bus.

``run_lockstep`` runs the same two nodes on the same bus without a clock: unit
tick ``k``, then (every ``controller.dt_s``) the controller's tick, in that
order, so a run is the same every time. The bus protocol, the safety logic and
the faults a test injects by tick are then checked by tick index, whatever the
machine's load; the order is the bench's best case (a command acts at the
unit's next tick).

Third-party models: pass ``plant=`` (any ``ehb.plant.PlantLike``) to put
your plant on the unit's side against the library's controllers (a plant with
faults, ``ehb.faults.FaultyPlant``, is one; ``commands_lost_from_s`` cuts the
controller off the unit from that time), or run
``ControllerNode`` with your own controller (the contract of
``ehb.control.base``) against ``ehb rcp plant`` on any python-can interface.
"""

from __future__ import annotations

import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from ehb.control.base import Controller
from ehb.params import PlantParams
from ehb.plant.contract import PlantLike
from ehb.rcp.nodes import ControllerNode, NodeReport, UnitNode, shared_start, summary
from ehb.rcp.pacing import NoGC, Pacer, make_realtime
from ehb.results import SimResult
from ehb.sim.maneuvers import Maneuver
from ehb.ticks import whole_multiple


@dataclass
class BenchRun:
    """A bench run: the traces as a SimResult, and both nodes' reports."""

    result: SimResult
    unit: NodeReport
    controller: NodeReport

    def summary(self) -> dict[str, Any]:
        return summary(self.unit, self.controller)


def to_result(unit: NodeReport, ctrl: NodeReport, dt_s: float, ctrl_dt_s: float,
              maneuver: str, controller: str, supply_voltage_v: float) -> SimResult:
    """The unit's 1 kHz log with the controller's reference held between its ticks.

    The pressure is the plant's true one where it reports it, else its reading;
    the motor power is ``supply voltage x duty x current`` (NaN where the plant
    reports no current).
    """
    u = unit.array()
    c = ctrl.array()
    t = np.array(unit.t)
    n = t.size
    ref = np.zeros(n)
    if c.size:
        idx = np.clip(np.searchsorted(np.array(ctrl.t), t, side="right") - 1, 0, None)
        ref = c[idx, 0]
    zeros = np.zeros(n)
    pressure = np.where(np.isnan(u[:, 0]), u[:, 1], u[:, 0])
    return SimResult(
        t=t, pressure_ref=ref, pressure=pressure, pressure_measured=u[:, 1],
        motor_pwm=u[:, 2], valve_pwm=u[:, 3], motor_speed=zeros,
        motor_current=u[:, 4], power_motor_w=supply_voltage_v * u[:, 2] * u[:, 4],
        power_valve_w=zeros, valve_position=zeros, hydraulic_work_j=float("nan"), dt_s=dt_s,
        controller_dt_s=ctrl_dt_s, maneuver=maneuver, controller=controller)


def _virtual_buses(n: int, prefix: str = "ehb") -> list[can.BusABC]:
    """``n`` endpoints of one fresh python-can virtual channel."""
    channel = f"{prefix}-{uuid.uuid4().hex[:8]}"
    return [can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
            for _ in range(n)]


def _nodes(buses: list[can.BusABC], maneuver: Maneuver, controller: Controller,
           params: PlantParams, plant: PlantLike | None, seed: int, unit_log: str | None,
           controller_log: str | None,
           commands_lost_from_s: float | None = None) -> tuple[UnitNode, ControllerNode]:
    unit = UnitNode(buses[0], params, plant=plant, pedal=maneuver.pedal,
                    initial_pressure_mpa=maneuver.initial_pressure_mpa,
                    control_period_s=controller.dt_s, seed=seed, log=unit_log,
                    commands_lost_from_s=commands_lost_from_s)
    ctrl = ControllerNode(buses[1], controller, maneuver, params, log=controller_log)
    return unit, ctrl


def _bench_run(unit: UnitNode, ctrl: ControllerNode, maneuver: Maneuver,
               params: PlantParams) -> BenchRun:
    result = to_result(unit.report, ctrl.report, unit.dt_s, ctrl.dt_s, maneuver.name,
                       ctrl.controller.name, params.motor.supply_voltage_v)
    return BenchRun(result, unit.report, ctrl.report)


def run_in_process(maneuver: Maneuver, controller: Controller,
                   params: PlantParams | None = None, plant: PlantLike | None = None,
                   seed: int = 0, unit_log: str | None = None,
                   controller_log: str | None = None,
                   commands_lost_from_s: float | None = None) -> BenchRun:
    """Both parts on a fresh ``virtual`` bus in threads, in real time, for
    ``maneuver.duration_s``."""
    params = params if params is not None else PlantParams()
    buses = _virtual_buses(2)
    try:
        unit, ctrl = _nodes(buses, maneuver, controller, params, plant, seed, unit_log,
                            controller_log, commands_lost_from_s)
        pu, pc = Pacer(unit.dt_s), Pacer(ctrl.dt_s)
        stop = threading.Event()
        threads = [threading.Thread(target=unit.run, args=(maneuver.duration_s, stop, pu),
                                    name="ehb-unit"),
                   # the controller outlives the unit by a few periods, so that the
                   # unit does not see the end of the run as a command timeout
                   threading.Thread(target=ctrl.run, args=(maneuver.duration_s + 5 * ctrl.dt_s,
                                                           stop, pc), name="ehb-controller")]
        with NoGC():
            shared_start(pu, pc)           # after the collector ran, not before
            for th in threads:
                th.start()
            threads[0].join()
            stop.set()
            threads[1].join()
    finally:
        for b in buses:
            b.shutdown()
    return _bench_run(unit, ctrl, maneuver, params)


def _node_process(make_node: Callable[[can.BusABC], UnitNode | ControllerNode], channel: str,
                  duration_s: float, conn: Any, realtime: bool = False,
                  cpu: int | None = None) -> None:
    """A child process: join the bus, build the node, say ready, run from the shared
    start the parent sends, send the report back. ``realtime`` puts the process in the
    real-time class first (pinned to ``cpu``, None: not pinned)."""
    rt = make_realtime(cpu=cpu) if realtime else None
    bus = can.Bus(interface="ehb_local", channel=channel, receive_own_messages=False)
    try:
        node = make_node(bus)
        conn.send("ready")
        t0_ns = conn.recv()
        pacer = Pacer(node.dt_s)
        pacer.start(t0_ns)
        with NoGC():
            report = node.run(duration_s, None, pacer)
        report.realtime = rt
        conn.send(report)
    except BaseException as exc:           # the parent reports it; the child just ends
        conn.send(exc)
    finally:
        bus.shutdown()
        conn.close()


def run_in_processes(maneuver: Maneuver, controller: Controller,
                     params: PlantParams | None = None, plant: PlantLike | None = None,
                     seed: int = 0, unit_log: str | None = None,
                     controller_log: str | None = None, lead_s: float = 0.2,
                     commands_lost_from_s: float | None = None,
                     realtime: bool = False) -> BenchRun:
    """The unit and the controller as two processes on an ``ehb_local`` bus, in real
    time, for ``maneuver.duration_s`` (Linux: the processes are forked, so the
    controller and plant objects need not be picklable; the reports come back).

    ``realtime``: each part in the real-time class (``ehb.rcp.pacing.make_realtime``:
    SCHED_FIFO, its own CPU where there are two or more, memory locked); what the
    system allowed is in each report's ``realtime``."""
    import multiprocessing as mp
    import os
    import time

    params = params if params is not None else PlantParams()
    channel = f"ehb-{uuid.uuid4().hex[:8]}"
    ctx = mp.get_context("fork")
    unit_args = dict(params=params, plant=plant, pedal=maneuver.pedal,
                     initial_pressure_mpa=maneuver.initial_pressure_mpa,
                     control_period_s=controller.dt_s, seed=seed, log=unit_log,
                     commands_lost_from_s=commands_lost_from_s)

    def make_unit(bus: can.BusABC) -> UnitNode:
        return UnitNode(bus, **unit_args)  # type: ignore[arg-type]

    def make_ctrl(bus: can.BusABC) -> ControllerNode:
        return ControllerNode(bus, controller, maneuver, params, log=controller_log)

    # both parts tick on one grid from one start and end together: the unit's
    # last command arrives within a control period of its last tick, so neither
    # part sees the end of the run as the other one's silence
    ncpu = os.cpu_count() or 1
    cpus: list[int | None] = [ncpu - 1, 0] if ncpu >= 2 else [None, None]
    parts = [(make_unit, maneuver.duration_s, cpus[0]), (make_ctrl, maneuver.duration_s, cpus[1])]
    pipes, procs = [], []
    for make, duration, cpu in parts:
        here, there = ctx.Pipe()
        proc = ctx.Process(target=_node_process,
                           args=(make, channel, duration, there, realtime, cpu),
                           name="ehb-bench-part")
        proc.start()
        pipes.append(here)
        procs.append(proc)
    try:
        for conn in pipes:
            first = conn.recv()
            if isinstance(first, BaseException):
                raise first
        t0_ns = time.monotonic_ns() + round(lead_s * 1e9)
        for conn in pipes:
            conn.send(t0_ns)
        reports = [conn.recv() for conn in pipes]
    finally:
        for proc in procs:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.kill()
    for rep in reports:
        if isinstance(rep, BaseException):
            raise rep
    unit_rep, ctrl_rep = reports
    result = to_result(unit_rep, ctrl_rep, params.solver.plant_dt_s if plant is None
                       else plant.dt_s, controller.dt_s, maneuver.name, controller.name,
                       params.motor.supply_voltage_v)
    return BenchRun(result, unit_rep, ctrl_rep)


#: ``hook(k, bus)``: called before unit tick ``k`` with a third endpoint of the bus
TickHook = Callable[[int, can.BusABC], None]


def run_lockstep(maneuver: Maneuver, controller: Controller,
                 params: PlantParams | None = None, plant: PlantLike | None = None,
                 seed: int = 0, *, unit_ticks: int | None = None,
                 controller_ticks: int | None = None, before_tick: TickHook | None = None,
                 wrap_controller_bus: Callable[[can.BusABC], Any] | None = None,
                 unit_log: str | None = None, controller_log: str | None = None,
                 commands_lost_from_s: float | None = None) -> BenchRun:
    """Both parts on a fresh ``virtual`` bus, ticked in a fixed order without a clock.

    Parameters
    ----------
    unit_ticks, controller_ticks : int, optional
        How many ticks each part runs (default: both the maneuver's duration).
        A part whose ticks are used up has
        stopped: the other one sees it go silent at that tick.
    before_tick : callable, optional
        ``before_tick(k, bus)`` runs before unit tick ``k`` on a third endpoint
        of the bus: inject frames there, by tick.
    wrap_controller_bus : callable, optional
        ``wrap(bus) -> bus``: the controller sends and receives through the
        returned object (drop or corrupt its frames, by its own tick).
    """
    params = params if params is not None else PlantParams()
    buses = _virtual_buses(3)
    try:
        unit, ctrl = _nodes(buses, maneuver, controller, params, plant, seed, unit_log,
                            controller_log, commands_lost_from_s)
        if wrap_controller_bus is not None:
            ctrl.bus = wrap_controller_bus(buses[1])
        every = whole_multiple(ctrl.dt_s, unit.dt_s, "controller period vs unit tick")
        n_unit = round(maneuver.duration_s / unit.dt_s) if unit_ticks is None else unit_ticks
        n_ctrl = -(-n_unit // every) if controller_ticks is None else controller_ticks
        unit.reset()
        ctrl.reset()
        try:
            for k in range(max(n_unit, n_ctrl * every)):
                if before_tick is not None:
                    before_tick(k, buses[2])
                if k < n_unit:
                    unit.tick(k)
                if k % every == 0 and k // every < n_ctrl:
                    ctrl.tick(k // every)
        finally:
            unit.close()
            ctrl.close()
    finally:
        for b in buses:
            b.shutdown()
    return _bench_run(unit, ctrl, maneuver, params)
