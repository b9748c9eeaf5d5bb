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


def count_starts(u: np.ndarray) -> int:
    """Off -> on transitions of a command (a run that starts on counts one)."""
    on = u > 0.0
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))


def _hold_ends(ref: Any, min_len: int, tol: float) -> Any:  # pragma: no cover - jit
    """The holds of ``overshoot``: rows ``[i0, i1)`` where the reference stays within
    ``tol`` of its value at ``i0`` for at least ``min_len`` samples (a pedal-derived
    reference jitters), at most ``n // min_len + 1`` of them."""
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


def _overshoot_scan(ref: Any, y: Any, segs: Any,
                    min_change: float) -> Any:  # pragma: no cover - jit
    """The loop of ``overshoot`` over the holds ``segs`` of ``_hold_ends``:
    ``(found, best_mpa, its change)``; on float64 arrays, the same medians and
    comparisons as numpy's calls (a NaN in a hold included)."""
    found = False
    best = 0.0
    best_change = 0.0
    prev_level = ref[0]
    for s in range(segs.shape[0]):
        i0 = segs[s, 0]
        i1 = segs[s, 1]
        level = np.median(ref[i0:i1])
        change = level - prev_level
        prev_level = level
        if i0 == 0 or abs(change) < min_change:
            continue        # no change leads into this hold
        sign = 1.0 if change > 0.0 else (-1.0 if change < 0.0 else 0.0)    # np.sign
        peak = sign * (y[i0] - level)
        for k in range(i0 + 1, i1):
            v = sign * (y[k] - level)
            if v != v:              # np.max of a hold with a NaN is NaN
                peak = v
                break
            if v > peak:
                peak = v
        os_mpa = peak if peak > 0.0 else 0.0    # Python's max(0.0, peak): 0 for a NaN
        if not found or os_mpa > best:
            found, best, best_change = True, os_mpa, change
    return found, best, best_change


def _compile(fn: Any) -> Any:
    # compiled: a jittery (pedal-derived) reference makes the scan quadratic in Python,
    # and numpy's per-hold calls cost more than the runs' loops
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return fn
    return numba.njit(cache=True)(fn)


_hold_ends_fn = _compile(_hold_ends)
_overshoot_scan_fn = _compile(_overshoot_scan)


def overshoot(t: np.ndarray, ref: np.ndarray, y: np.ndarray, min_hold_s: float = 0.3,
              tol_mpa: float = 0.03,
              min_change_mpa: float = 0.2) -> tuple[float | None, float | None]:
    """Largest overshoot past a held reference, in MPa and % of the change into it.

    A hold is the reference staying within ``tol_mpa`` for ``min_hold_s``; only
    changes of at least ``min_change_mpa`` into a hold count.
    """
    if np.shape(y) != np.shape(ref):
        raise ValueError(f"overshoot needs the reference and the pressure on one grid; got "
                         f"{np.shape(ref)} and {np.shape(y)} samples")
    dt = float(t[1] - t[0])
    r = np.ascontiguousarray(ref, dtype=float)
    segs = _hold_ends_fn(r, int(max(2, round(min_hold_s / dt))), float(tol_mpa))
    found, best, change = _overshoot_scan_fn(r, np.ascontiguousarray(y, dtype=float), segs,
                                             float(min_change_mpa))
    if not found:
        return None, None
    return float(best), 100.0 * float(best) / abs(float(change))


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
        motor_starts=count_starts(result.motor_pwm[:-1]),
        valve_switches=count_starts(result.valve_pwm[:-1]),
        motor_on_time_s=float(np.count_nonzero(result.motor_pwm[:-1] > 0) * dt),
        valve_on_time_s=float(np.count_nonzero(result.valve_pwm[:-1] > 0) * dt),
        energy_j=e_m + e_v, energy_motor_j=e_m, energy_valve_j=e_v,
        hydraulic_work_j=result.hydraulic_work_j,
    )
