"""Running the bench: both parts in one process on a virtual bus, or one part alone.

``run_in_process`` starts the unit and the controller in two threads on a
python-can ``virtual`` bus, each paced on its own absolute deadlines from one
shared start, and returns the run as a ``SimResult`` (so the same metrics as
``ehb simulate`` apply) with the bench's counters and pacing.

Third-party models: pass ``plant=`` (any object with ``dt_s``,
``reset(pressure_mpa)`` and ``step(motor_pwm, valve_pwm) -> pressure_mpa``) to
put your plant on the unit's side against the library's controllers, or run
``ControllerNode`` with your own controller object (``dt_s``, ``reset()``,
``step(t_s, pressure_ref_mpa, pressure_mpa) -> PwmCommand``) against
``ehb rcp plant`` on any python-can interface.
"""

from __future__ import annotations

import threading
import uuid
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from ehb.control.base import Controller
from ehb.params import PlantParams
from ehb.rcp.nodes import BenchPlant, ControllerNode, NodeReport, UnitNode, shared_start, summary
from ehb.rcp.pacing import NoGC, Pacer
from ehb.sim.loop import SimResult
from ehb.sim.maneuvers import Maneuver


@dataclass
class BenchRun:
    """A bench run: the traces as a SimResult, and both nodes' reports."""

    result: SimResult
    unit: NodeReport
    controller: NodeReport

    def summary(self) -> dict[str, Any]:
        return summary(self.unit, self.controller)


def to_result(unit: NodeReport, ctrl: NodeReport, dt_s: float, ctrl_dt_s: float,
              maneuver: str, controller: str) -> SimResult:
    """The unit's 1 kHz log with the controller's reference held between its ticks."""
    u = unit.array()
    c = ctrl.array()
    t = np.array(unit.t)
    n = t.size
    ref = np.zeros(n)
    if c.size:
        idx = np.clip(np.searchsorted(np.array(ctrl.t), t, side="right") - 1, 0, None)
        ref = c[idx, 0]
    zeros = np.zeros(n)
    return SimResult(
        t=t, pressure_ref=ref, pressure=u[:, 0], pressure_measured=u[:, 1],
        motor_pwm=u[:, 2], valve_pwm=u[:, 3], motor_speed=zeros,
        motor_current=u[:, 4], power_motor_w=12.0 * u[:, 2] * u[:, 4], power_valve_w=zeros,
        valve_position=zeros, hydraulic_work_j=float("nan"), dt_s=dt_s,
        controller_dt_s=ctrl_dt_s, maneuver=maneuver, controller=controller)


def run_in_process(maneuver: Maneuver, controller: Controller,
                   params: PlantParams | None = None, plant: BenchPlant | None = None,
                   seed: int = 0, unit_log: str | None = None,
                   controller_log: str | None = None,
                   faults: Any = None) -> BenchRun:
    """Both parts on a fresh ``virtual`` bus in threads, for ``maneuver.duration_s``.

    ``faults`` (tests): a callable ``faults(bus, stop)`` run in a third thread on
    the same bus, to inject bad frames.
    """
    params = params if params is not None else PlantParams()
    channel = f"ehb-{uuid.uuid4().hex[:8]}"
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
             for _ in range(3)]
    try:
        unit = UnitNode(buses[0], params, plant=plant, pedal=maneuver.pedal,
                        initial_pressure_mpa=maneuver.initial_pressure_mpa,
                        control_period_s=controller.dt_s, seed=seed, log=unit_log)
        ctrl = ControllerNode(buses[1], controller, maneuver, params, log=controller_log)
        pu, pc = Pacer(unit.dt_s), Pacer(ctrl.dt_s)
        stop = threading.Event()
        threads = [threading.Thread(target=unit.run, args=(maneuver.duration_s, stop, pu),
                                    name="ehb-unit"),
                   # the controller outlives the unit by a few periods, so that the
                   # unit does not see the end of the run as a command timeout
                   threading.Thread(target=ctrl.run, args=(maneuver.duration_s + 5 * ctrl.dt_s,
                                                           stop, pc), name="ehb-controller")]
        if faults is not None:
            threads.append(threading.Thread(target=faults, args=(buses[2], stop),
                                            name="ehb-faults", daemon=True))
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
    result = to_result(unit.report, ctrl.report, unit.dt_s, ctrl.dt_s, maneuver.name,
                       getattr(controller, "name", type(controller).__name__))
    return BenchRun(result, unit.report, ctrl.report)
