"""The design's maneuvers and the cost of one run on them (docs/design.md).

Each run of a candidate on the identified models (``ehb.design.search``) is
judged on a :class:`DesignManeuver` and costs (:func:`run_cost`)

    J = (t90 / t90_full - 1) + 0.2 * overshoot_% + 2 * rms_MPa
        + 0.01 * motor_starts + 0.002 * valve_switches + 0.05 * effort_s

where ``t90_full`` is that model's own rise under full motor input (no
controller rises faster on it), the overshoot is in % of the step (the
undershoot for the release), the RMS error is taken after the maneuver's
settle-in, and ``effort`` is the integral of the two PWM duties. Starts and
switches are counted as ``ehb simulate`` counts them (``ehb.sim.metrics``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehb.sim.metrics import count_starts

#: cost weights (module notes; docs/design.md)
W_OVERSHOOT = 0.2        # per % of the step
W_RMS = 2.0              # per MPa
W_STARTS = 0.01          # per motor start
W_SWITCHES = 0.002       # per valve switch
W_EFFORT = 0.05          # per second of full duty


@dataclass(frozen=True)
class DesignManeuver:
    """A reference on the controller grid, and how its runs are judged.

    ``kind``: ``"step"`` (rise and overshoot to ``target_mpa``), ``"release"``
    (undershoot below ``target_mpa`` from ``y0_mpa``), ``"track"`` (RMS error
    after ``settle_s``).
    """

    name: str
    kind: str
    knots_s: tuple[float, ...]
    knots_mpa: tuple[float, ...]
    duration_s: float
    y0_mpa: float = 0.0
    target_mpa: float = 0.0
    settle_s: float = 0.0
    sine_hz: float = 0.0
    sine_amp_mpa: float = 0.0
    sine_from_s: float = 0.0

    def reference(self, ts_s: float) -> np.ndarray:
        t = np.arange(int(round(self.duration_s / ts_s))) * ts_s
        r = np.interp(t, self.knots_s, self.knots_mpa)
        if self.sine_hz > 0:
            on = t >= self.sine_from_s
            r = r + np.where(on, self.sine_amp_mpa
                             * np.sin(2 * np.pi * self.sine_hz * (t - self.sine_from_s)), 0.0)
        return r


def _step(target: float) -> DesignManeuver:
    return DesignManeuver(f"step {target:g}", "step", (0.0, 0.1, 0.1), (0.0, 0.0, target), 2.0,
                          target_mpa=target)


#: The design maneuvers: steps to 2, 5, 8, 12 MPa; a release step 8 -> 2 MPa; a
#: 10 MPa/s ramp to 10 MPa; a 1 Hz +-2 MPa sine about 5 MPa.
DESIGN_MANEUVERS: tuple[DesignManeuver, ...] = (
    _step(2.0), _step(5.0), _step(8.0), _step(12.0),
    DesignManeuver("release 8-2", "release", (0.0, 0.2, 0.2), (8.0, 8.0, 2.0), 2.0, y0_mpa=8.0,
                   target_mpa=2.0),
    DesignManeuver("ramp 10 MPa/s", "track", (0.0, 0.5, 1.5, 3.0), (0.0, 0.0, 10.0, 10.0), 3.0,
                   settle_s=1.0),
    DesignManeuver("sine 1 Hz", "track", (0.0, 0.5, 1.0, 4.0), (0.0, 5.0, 5.0, 5.0), 4.0,
                   settle_s=1.5, sine_hz=1.0, sine_amp_mpa=2.0, sine_from_s=1.0),
)


@dataclass(frozen=True)
class RunScore:
    """The judged numbers of one run on the surrogate, and its cost."""

    cost: float
    t90_ratio: float = math.nan
    overshoot_pct: float = math.nan
    rms_mpa: float = math.nan
    motor_starts: int = 0
    valve_switches: int = 0


def run_cost(m: DesignManeuver, y: np.ndarray, vm: np.ndarray, vv: np.ndarray, ts_s: float,
             t90_full_s: float) -> RunScore:
    """Score one run (module notes): ``y`` true pressure, ``vm``/``vv`` duties per step."""
    if not np.all(np.isfinite(y)):
        return RunScore(math.inf)
    t = np.arange(y.size) * ts_s
    starts, switches = count_starts(vm), count_starts(vv)
    j = W_STARTS * starts + W_SWITCHES * switches + W_EFFORT * float(np.sum(vm + vv)) * ts_s
    t90 = os = rms = math.nan
    ref = m.reference(ts_s)
    if m.kind == "step":
        after = t >= m.knots_s[1]
        hit = np.flatnonzero(after & (y >= 0.9 * m.target_mpa))
        t90_s = (t[hit[0]] - m.knots_s[1]) if hit.size else m.duration_s
        t90 = t90_s / t90_full_s if math.isfinite(t90_full_s) else 1.0
        os = max(0.0, float(y[after].max()) - m.target_mpa) / m.target_mpa * 100.0
        j += (t90 - 1.0) + W_OVERSHOOT * os
    elif m.kind == "release":
        after = t >= m.knots_s[1]
        drop = m.y0_mpa - m.target_mpa
        os = max(0.0, m.target_mpa - float(y[after].min())) / drop * 100.0
        tail = t >= m.knots_s[1] + 0.5
        rms = float(np.sqrt(np.mean((y[tail] - ref[tail]) ** 2)))
        j += W_OVERSHOOT * os + W_RMS * rms
    else:
        tail = t >= m.settle_s
        rms = float(np.sqrt(np.mean((y[tail] - ref[tail]) ** 2)))
        j += W_RMS * rms
    return RunScore(j, t90, os, rms, starts, switches)
