"""What the bench's two parts share: the report, the event log, the pacing loop.

``_Node`` is the base of ``ehb.rcp.nodes.UnitNode`` and ``ControllerNode``: its
``run`` paces ``tick`` on absolute deadlines; ``summary`` is the bench's count
of frames, safe states and the unit's pacing (module notes of
``ehb.rcp.nodes``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import can
import numpy as np

from ehb.rcp.mdflog import MdfLog
from ehb.rcp.pacing import Pacer, PacingStats


class Event(NamedTuple):
    """Something a node logged: its tick index, the tick's time (s), what happened."""

    tick: int
    t_s: float
    text: str


@dataclass
class NodeReport:
    """What a node counted, and its pacing."""

    frames_sent: int = 0
    frames_received: int = 0
    frames_bad: int = 0
    safe_state_entries: int = 0
    fallback: bool = False
    events: list[Event] = field(default_factory=list)
    pacing: PacingStats | None = None
    #: what the real-time set-up did (``ehb.rcp.pacing.make_realtime``); None: not asked
    realtime: str | None = None
    t: list[float] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float) if self.rows else np.zeros((0, 0))

    def first(self, text: str) -> Event | None:
        """The first event whose text contains ``text``, or None."""
        return next((e for e in self.events if text in e.text), None)


UNIT_CHANNELS = {"pressure": "MPa", "pressure_measured": "MPa", "motor_pwm": "-",
                 "valve_pwm": "-", "motor_current": "A", "status": "-",
                 "pedal_angle": "deg", "supply_voltage": "V"}
CONTROLLER_CHANNELS = {"pressure_ref": "MPa", "pressure_received": "MPa",
                       "motor_pwm_cmd": "-", "valve_pwm_cmd": "-", "safe_hold": "-"}


class _Node:
    """What both parts share: ``reset``, ``tick(k)``, and ``run`` pacing ``tick``."""

    bus: can.BusABC
    dt_s: float
    log: MdfLog | None
    report: NodeReport

    def reset(self) -> None:
        raise NotImplementedError

    def tick(self, k: int) -> None:
        raise NotImplementedError

    def run(self, duration_s: float, stop: threading.Event | None = None,
            pacer: Pacer | None = None) -> NodeReport:
        """``tick`` on the pacer's deadlines for ``duration_s`` (or until ``stop``)."""
        pacer = _ready(self.bus, pacer, self.dt_s)
        self.reset()
        try:
            for _ in range(round(duration_s / self.dt_s)):
                if stop is not None and stop.is_set():
                    break
                self.tick(pacer.wait())
        finally:
            self.report.pacing = pacer.stats()
            self.close()
        return self.report

    def close(self) -> None:
        """Flush and close the log."""
        if self.log is not None:
            self.log.close()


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
    t0 = pacers[0].clock_ns() + round(lead_s * 1e9)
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
        out["controller_lateness_max_us"] = ctrl.pacing.max_us
        out["controller_missed_deadlines"] = ctrl.pacing.missed
    if unit.realtime is not None:
        out["realtime"] = unit.realtime
    out.update({"frames_sent": unit.frames_sent + ctrl.frames_sent,
                "frames_bad": unit.frames_bad + ctrl.frames_bad,
                "safe_state_entries": unit.safe_state_entries + ctrl.safe_state_entries,
                "fallback": unit.fallback})
    return out
