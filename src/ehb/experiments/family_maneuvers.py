"""The family benchmark's maneuvers, what can physically follow them, and per-run metrics.

The maneuver set (issue 12, "The family benchmark"), each an
:class:`ehb.sim.maneuvers.Maneuver` under its own name:

* ``step-2``, ``step-5``, ``step-8``, ``step-12``: ``ehb.sim.maneuvers.step(target)``
  (from rest at 0.1 s, 2 s long);
* ``staircase``: the built-in one (2-4-6-8-6-4-2-0 MPa, 10 s);
* ``ramp-10``, ``ramp-20``, ``ramp-40``: 0 MPa held 0.5 s, a ramp at 10, 20,
  40 MPa/s to 10 MPa, held 1.5 s;
* ``sine-0.5hz``, ``sine-1hz``, ``sine-2hz``: 5 +- 2 MPa after a ramp-in
  (0 MPa to 0.5 s, a ramp to 5 MPa at 1.0 s, then the sine; knots every 10 ms
  as in the built-in ``sine``, a chord error under 0.004 MPa at 2 Hz), 5 s;
* ``sine``: the built-in 4 +- 3 MPa at 0.5 Hz, 10 s;
* the pedal maneuvers of ``ehb.pedal.profiles.PEDAL_MANEUVERS`` (the reference
  comes from the pedal through its sensor, the Levant differentiator and eq 22).

Which variants can follow a ramp: its **full-PWM slope** ``s_full``, the mean
slope of the plant at full motor PWM from rest between 10 % and 90 % of the
ramp's span (the dead time before the rise excluded),

    s_full = 0.8 P_top / (t_full(0.9 P_top) - t_full(0.1 P_top))

with ``t_full(p)`` the time full PWM takes to reach ``p`` (``ehb.sim.limits.
time_optimal_t90(params, p / 0.9)``). A variant *cannot follow* a ramp of rate
``R`` when ``s_full < R``; the benchmark counts those apart.

Per-run metrics (on the true wheel pressure; ``nan`` where one does not apply):

* ``overshoot_pct``: ``ehb.sim.metrics.overshoot`` in % of the change into the
  hold (steps; also staircase, ramps and pedal maneuvers, which hold);
* ``overshoot_seen_pct``: the same on the pressure as the controller reads it,
  without the sensor's noise: ``max(y + offset, 0) - zero``, with ``offset``
  the sensor's zero error (it clips at 0) and ``zero`` the zero the controller
  subtracts (``run_metrics``'s ``sensor_offset_mpa`` and ``sensor_zero_mpa``).
  A zero below 0 that the bench record does not show (docs/model.md §29)
  holds ``y`` above the reference by ``-offset`` when the reading is on it,
  which ``overshoot_pct`` counts and no controller on that sensor can see.
  The difference of the two is the sensor's share;
* ``overshoot_floor_pct``: the sensor's share where it is positive, whatever
  the run did: the ``overshoot_pct`` of a run whose reading settles exactly on
  the reference, the overshoot of ``yr + max(0, zero - offset)``. A controller
  whose reading reaches the reference in the hold does no better on
  ``overshoot_pct``; one that settles with its reading short of it (inside a
  dead zone) does better by that much, at that steady error on every sensor
  (docs/model.md §29);
* ``t90_ratio``: t90 / the variant's full-PWM t90 (``time_optimal_t90``), steps
  to 5, 8 and 12 MPa (``inf`` if the run never reaches 90 % of the step);
* ``rms_after_1s_mpa``: ``sqrt(mean((y - yr)^2))`` over the samples with t >= 1 s;
* ``motor_starts``, ``valve_switches``, ``energy_j``: from
  ``ehb.sim.metrics.compute_metrics``.

Symbols: ``yr`` reference (MPa), ``y`` true wheel pressure (MPa), ``R`` ramp
rate (MPa/s), ``P_top`` the ramp's top (MPa).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ehb.params import PlantParams
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.results import SimResult
from ehb.sim.limits import UnreachableTarget, time_optimal_t90
from ehb.sim.maneuvers import Maneuver, pedal_maneuver, sine, staircase, step
from ehb.sim.metrics import compute_metrics, overshoot

STEP_TARGETS_MPA = (2.0, 5.0, 8.0, 12.0)
#: the steps whose rise is judged against the variant's full-PWM rise (issue 13)
T90_TARGETS_MPA = (5.0, 8.0, 12.0)
RAMP_RATES_MPA_S = (10.0, 20.0, 40.0)
RAMP_TOP_MPA = 10.0
RAMP_START_S = 0.5
RAMP_HOLD_S = 1.5
SINE_FREQUENCIES_HZ = (0.5, 1.0, 2.0)
SINE_MEAN_MPA = 5.0
SINE_AMPLITUDE_MPA = 2.0
SINE_DURATION_S = 5.0
#: the RMS error skips the first second (the ramp-in of the sines, the start of a step)
RMS_FROM_S = 1.0

#: the metrics of every run, in table order
METRICS = ("overshoot_pct", "t90_ratio", "rms_after_1s_mpa", "motor_starts",
           "valve_switches", "energy_j", "overshoot_seen_pct", "overshoot_floor_pct")
#: maneuver groups, in table order
GROUPS = ("steps", "staircase", "ramps", "sines", "sine", "pedal")


@dataclass(frozen=True)
class FamilyManeuver:
    """A maneuver of the benchmark: its key, its group, and what is judged on it.

    Attributes
    ----------
    key : str
        Name in the tables (also the maneuver's ``name``).
    group : str
        One of ``GROUPS``.
    maneuver : Maneuver
        The reference (or pedal) profile.
    ramp_rate_mpa_s : float or None
        For ramps: the rate, against which each variant's full-PWM slope is judged.
    t90_target_mpa : float or None
        For steps in ``T90_TARGETS_MPA``: the target whose full-PWM t90 divides the run's.
    """

    key: str
    group: str
    maneuver: Maneuver
    ramp_rate_mpa_s: float | None = None
    t90_target_mpa: float | None = None

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise ValueError(f"maneuver group {self.group!r} is not one of {', '.join(GROUPS)}")


def ramp_to(rate_mpa_s: float, top_mpa: float = RAMP_TOP_MPA) -> Maneuver:
    """0 MPa for ``RAMP_START_S``, a ramp at ``rate_mpa_s`` to ``top_mpa``, held ``RAMP_HOLD_S``."""
    if not (math.isfinite(rate_mpa_s) and rate_mpa_s > 0.0):
        raise ValueError(f"ramp rate must be a finite rate > 0 MPa/s, got {rate_mpa_s!r}")
    t_top = RAMP_START_S + top_mpa / rate_mpa_s
    return Maneuver(f"ramp-{rate_mpa_s:g}", np.array([0.0, RAMP_START_S, t_top]),
                    np.array([0.0, 0.0, top_mpa]), t_top + RAMP_HOLD_S,
                    f"{rate_mpa_s:g} MPa/s ramp to {top_mpa:g} MPa after {RAMP_START_S:g} s, "
                    f"held {RAMP_HOLD_S:g} s")


def sine_around(frequency_hz: float, mean_mpa: float = SINE_MEAN_MPA,
                amplitude_mpa: float = SINE_AMPLITUDE_MPA,
                duration_s: float = SINE_DURATION_S) -> Maneuver:
    """``mean +- amplitude`` at ``frequency_hz`` from 1 s, after a ramp-in (as ``sine``)."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0.0):
        raise ValueError(f"sine frequency must be finite and > 0 Hz, got {frequency_hz!r}")
    if not 0.0 <= amplitude_mpa <= mean_mpa:
        raise ValueError(f"sine amplitude {amplitude_mpa!r} MPa must lie in [0, mean "
                         f"{mean_mpa!r} MPa]: a reference below 0 MPa cannot be braked")
    t = np.arange(1.0, max(duration_s, 1.0) + 1e-9, 0.01)
    p = mean_mpa + amplitude_mpa * np.sin(2 * np.pi * frequency_hz * (t - 1.0))
    return Maneuver(f"sine-{frequency_hz:g}hz", np.concatenate([[0.0, 0.5], t]),
                    np.concatenate([[0.0, 0.0], p]), duration_s,
                    f"{mean_mpa:g} +- {amplitude_mpa:g} MPa sine at {frequency_hz:g} Hz")


def _renamed(m: Maneuver, key: str) -> Maneuver:
    return dataclasses.replace(m, name=key)


def maneuver_set() -> tuple[FamilyManeuver, ...]:
    """Every maneuver of the benchmark, in table order (module notes)."""
    out: list[FamilyManeuver] = []
    for target in STEP_TARGETS_MPA:
        key = f"step-{target:g}"
        out.append(FamilyManeuver(key, "steps", _renamed(step(target), key),
                                  t90_target_mpa=target if target in T90_TARGETS_MPA else None))
    out.append(FamilyManeuver("staircase", "staircase", staircase()))
    for rate in RAMP_RATES_MPA_S:
        m = ramp_to(rate)
        out.append(FamilyManeuver(m.name, "ramps", m, ramp_rate_mpa_s=rate))
    for f in SINE_FREQUENCIES_HZ:
        m = sine_around(f)
        out.append(FamilyManeuver(m.name, "sines", m))
    out.append(FamilyManeuver("sine", "sine", sine()))
    for name in PEDAL_MANEUVERS:
        out.append(FamilyManeuver(name, "pedal", pedal_maneuver(name)))
    return tuple(out)


def full_pwm_time_s(params: PlantParams, pressure_mpa: float) -> float:
    """Time full motor PWM takes from rest to ``pressure_mpa``; ``inf`` if never (10 s)."""
    try:
        # time_optimal_t90 stops at 90 % of its target
        return time_optimal_t90(params, pressure_mpa / 0.9)
    except UnreachableTarget:
        return math.inf


def full_pwm_slope(params: PlantParams, top_mpa: float = RAMP_TOP_MPA) -> float:
    """The full-PWM slope between 10 % and 90 % of ``top_mpa`` (MPa/s; module notes)."""
    # s_full = 0.8 P_top / (t_full(0.9 P_top) - t_full(0.1 P_top))
    dt = full_pwm_time_s(params, 0.9 * top_mpa) - full_pwm_time_s(params, 0.1 * top_mpa)
    return 0.8 * top_mpa / dt if math.isfinite(dt) and dt > 0 else 0.0


def cannot_follow(slope_mpa_s: float, fm: FamilyManeuver) -> bool:
    """Whether a variant of full-PWM slope ``slope_mpa_s`` cannot follow ramp ``fm``."""
    return fm.ramp_rate_mpa_s is not None and slope_mpa_s < fm.ramp_rate_mpa_s


def rms_after(result: SimResult, t_from_s: float = RMS_FROM_S) -> float:
    """RMS of true pressure - reference over the samples with ``t >= t_from_s`` (MPa).

    ``nan`` when the run ends before ``t_from_s``.
    """
    keep = result.t >= t_from_s - 1e-9 * max(1.0, abs(t_from_s))   # a tick on a float grid
    if not np.any(keep):
        return math.nan
    e = result.pressure[keep] - result.pressure_ref[keep]
    return float(np.sqrt(np.mean(e ** 2)))


def _or_nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def run_metrics(result: SimResult, fm: FamilyManeuver,
                t90_full_s: float | None = None,
                sensor_offset_mpa: float = 0.0,
                sensor_zero_mpa: float = 0.0) -> dict[str, float]:
    """The benchmark's metrics of one run (module notes); keys ``METRICS``.

    ``t90_full_s`` is the variant's full-PWM t90 for ``fm.t90_target_mpa``
    (``time_optimal_t90``); without it, or on a maneuver without a t90 target,
    ``t90_ratio`` is ``nan``. ``sensor_offset_mpa`` is the sensor's zero error and
    ``sensor_zero_mpa`` the zero the controller subtracts (``overshoot_seen_pct``,
    ``overshoot_floor_pct``).
    """
    for name, x in (("sensor_offset_mpa", sensor_offset_mpa),
                    ("sensor_zero_mpa", sensor_zero_mpa)):
        if not math.isfinite(x):
            raise ValueError(f"{name} must be a finite number, got {x!r}")
    m = compute_metrics(result, fm.maneuver)
    read = np.maximum(result.pressure + sensor_offset_mpa, 0.0) - sensor_zero_mpa
    seen = overshoot(result.t, result.pressure_ref, read)[1]
    # the reading on the reference holds the pressure above it by what is not subtracted
    unseen = max(0.0, sensor_zero_mpa - sensor_offset_mpa)
    floor = overshoot(result.t, result.pressure_ref, result.pressure_ref + unseen)[1]
    ratio = math.nan
    if fm.t90_target_mpa is not None and t90_full_s is not None and math.isfinite(t90_full_s):
        # a run that never reaches 90 % of the step is infinitely slow, not left out
        ratio = m.t90_s / t90_full_s if m.t90_s is not None else math.inf
    return {
        "overshoot_pct": _or_nan(m.overshoot_pct),
        "t90_ratio": ratio,
        "rms_after_1s_mpa": rms_after(result),
        "motor_starts": float(m.motor_starts),
        "valve_switches": float(m.valve_switches),
        "energy_j": m.energy_j,
        "overshoot_seen_pct": _or_nan(seen),
        "overshoot_floor_pct": _or_nan(floor),
    }
