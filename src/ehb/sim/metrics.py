"""Tracking and actuator metrics of a closed-loop run, each computed from the run.

Definitions (all on the true wheel pressure, so that sensor noise does not
inflate them; pass ``measured=True`` to use the sensor signal as a bench must):

* overshoot: for every hold of the reference (within 0.03 MPa for at least
  0.3 s), the largest excursion past it in the direction of the change (of at
  least 0.2 MPa) that led into it; the largest over all holds, in MPa and in %
  of that change. For a step this is the classic overshoot. ``None`` when there
  is no hold.
* rise time 10-90 %, settling time (2 % band) and ``t90`` (first time at 90 %),
  step maneuvers only, measured from the step, with python-control's
  ``step_info`` definitions (first sample at or past the level; settled from the
  first sample after the last one outside the band).
* RMS and max absolute error, IAE = integral of ``|yr - y|``.
* motor starts and valve switches: commanded off -> on transitions (PWM 0 to
  > 0); on-time: time with the command > 0.
* energy: electrical energy of motor and valve coil (J).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehb.sim.loop import SimResult
from ehb.sim.maneuvers import Maneuver


@dataclass(frozen=True)
class Metrics:
    """The numbers a run is judged by. ``None`` where a metric does not apply."""

    overshoot_mpa: float | None
    overshoot_pct: float | None
    rise_time_s: float | None
    settling_time_s: float | None
    t90_s: float | None
    rms_error_mpa: float
    max_abs_error_mpa: float
    iae_mpa_s: float
    motor_starts: int
    valve_switches: int
    motor_on_time_s: float
    valve_on_time_s: float
    energy_j: float
    energy_motor_j: float
    energy_valve_j: float
    hydraulic_work_j: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _starts(u: np.ndarray) -> int:
    on = u > 0.0
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))


def _hold_ends(ref: Any, min_len: int, tol: float) -> Any:  # pragma: no cover - jit
    """The scan of ``_hold_segments``: rows ``[i0, i1)``, at most ``n // min_len + 1``."""
    n = ref.size
    segs = np.zeros((n // max(min_len, 1) + 1, 2), dtype=np.int64)
    m = 0
    i = 0
    while i < n - 1:
        j = i + 1
        while j < n and abs(ref[j] - ref[i]) <= tol:
            j += 1
        if j - i >= min_len:
            segs[m, 0] = i
            segs[m, 1] = j
            m += 1
            i = j
        else:
            i += 1
    return segs[:m]


def _compile_hold_ends() -> Any:
    # compiled: a jittery (pedal-derived) reference makes the scan quadratic in Python
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return _hold_ends
    return numba.njit(cache=True)(_hold_ends)


_hold_ends_fn = _compile_hold_ends()


def _hold_segments(ref: np.ndarray, min_len: int, tol: float) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where the reference stays within ``tol`` of its value at
    ``i0`` for at least ``min_len`` samples (a pedal-derived reference jitters)."""
    ends = _hold_ends_fn(np.ascontiguousarray(ref, dtype=float), int(min_len), float(tol))
    return [(int(a), int(b)) for a, b in ends]


def overshoot(t: np.ndarray, ref: np.ndarray, y: np.ndarray, min_hold_s: float = 0.3,
              tol_mpa: float = 0.03,
              min_change_mpa: float = 0.2) -> tuple[float | None, float | None]:
    """Largest overshoot past a held reference, in MPa and % of the change into it.

    A hold is the reference staying within ``tol_mpa`` for ``min_hold_s``; only
    changes of at least ``min_change_mpa`` into a hold count.
    """
    dt = float(t[1] - t[0])
    best_mpa: float | None = None
    best_pct: float | None = None
    prev_level = float(ref[0])
    for i0, i1 in _hold_segments(ref, max(2, round(min_hold_s / dt)), tol_mpa):
        level = float(np.median(ref[i0:i1]))
        change = level - prev_level
        prev_level = level
        if i0 == 0 or abs(change) < min_change_mpa:
            continue        # no change leads into this hold
        os_mpa = max(0.0, float(np.max(np.sign(change) * (y[i0:i1] - level))))
        if best_mpa is None or os_mpa > best_mpa:
            best_mpa, best_pct = os_mpa, 100.0 * os_mpa / abs(change)
    return best_mpa, best_pct


def step_times(t: np.ndarray, y: np.ndarray, t_step: float, target: float,
               settle_band: float = 0.02) -> tuple[float | None, float | None, float | None]:
    """Rise time 10-90 %, settling time and t90 after a step at ``t_step``."""
    k0 = int(np.searchsorted(t, t_step - 1e-12))
    ts, ys = t[k0:] - t[k0], y[k0:]
    i10 = np.flatnonzero(ys >= 0.1 * target)
    i90 = np.flatnonzero(ys >= 0.9 * target)
    rise = float(ts[i90[0]] - ts[i10[0]]) if i10.size and i90.size else None
    t90 = float(ts[i90[0]]) if i90.size else None
    outside = np.flatnonzero(np.abs(ys / target - 1.0) >= settle_band)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    settling = float(ts[settled]) if settled < ts.size else None
    return rise, settling, t90


def compute_metrics(result: SimResult, maneuver: Maneuver, *, measured: bool = False) -> Metrics:
    """All metrics of ``result`` run through ``maneuver``."""
    t, ref = result.t, result.pressure_ref
    y = result.pressure_measured if measured else result.pressure
    dt = result.dt_s
    err = ref - y
    os_mpa, os_pct = overshoot(t, ref, y)
    rise = settling = t90 = None
    if maneuver.step_time_s is not None and maneuver.step_target_mpa is not None:
        rise, settling, t90 = step_times(t, y, maneuver.step_time_s, maneuver.step_target_mpa)
    e_m = float(np.sum(result.power_motor_w[1:]) * dt)
    e_v = float(np.sum(result.power_valve_w[1:]) * dt)
    return Metrics(
        overshoot_mpa=os_mpa, overshoot_pct=os_pct, rise_time_s=rise,
        settling_time_s=settling, t90_s=t90,
        rms_error_mpa=float(np.sqrt(np.mean(err ** 2))),
        max_abs_error_mpa=float(np.max(np.abs(err))),
        iae_mpa_s=float(np.sum(np.abs(err[1:])) * dt),
        motor_starts=_starts(result.motor_pwm[:-1]),
        valve_switches=_starts(result.valve_pwm[:-1]),
        motor_on_time_s=float(np.count_nonzero(result.motor_pwm[:-1] > 0) * dt),
        valve_on_time_s=float(np.count_nonzero(result.valve_pwm[:-1] > 0) * dt),
        energy_j=e_m + e_v, energy_motor_j=e_m, energy_valve_j=e_v,
        hydraulic_work_j=result.hydraulic_work_j,
    )
