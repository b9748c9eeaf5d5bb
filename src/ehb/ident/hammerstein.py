"""Estimating the Hammerstein input maps from open-loop PWM steps (eq 9, Figs 5-6).

The paper fits piecewise-linear maps through the initial slopes of measured
responses. For each step of the PWM from zero to a level ``v`` we take the
initial slope

    s(v) = [x(t0 + T) - x(t0)] / T,   T = ``window_s`` (0.2 s by default)

of the pressure ``x = y`` (motor) or of the log pressure ``x = ln y`` (valve,
eq 38), and set ``u = f(v) = s(v) / s(1)``. Any fixed linear functional of the
response is proportional to the input of a linear plant, so this recovers the
static nonlinearity in front of the linear dynamics; the window only sets how
much noise enters. Slopes below ``dead_fraction`` of the largest count as zero
(the dead zone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.ident.data import DataError, Dataset
from ehb.maps import InputMap


@dataclass(frozen=True)
class StepTest:
    """One open-loop step found in a record: level, start index and slope."""

    level: float
    start: int
    slope: float


def find_steps(cmd: np.ndarray, other: np.ndarray, n_window: int) -> list[tuple[int, float]]:
    """Indices where ``cmd`` jumps from 0 to a level held for ``n_window`` samples
    while ``other`` (the other actuator) stays at 0."""
    out: list[tuple[int, float]] = []
    n = cmd.size
    # the rises 0 -> level, in order; a step taken skips the rises inside its window
    rises = np.flatnonzero((cmd[:-1] == 0.0) & (cmd[1:] > 0.0)) + 1
    free = 1
    for k in rises[rises < n - n_window].tolist():
        if k < free:
            continue
        seg = cmd[k:k + n_window]
        if np.all(seg == cmd[k]) and np.all(other[k - 1:k + n_window] == 0.0):
            out.append((k, float(cmd[k])))
            free = k + n_window
    return out


def _map_from_slopes(tests: list[StepTest], name: str, dead_fraction: float) -> InputMap:
    if len(tests) < 2:
        raise DataError(f"{name}: found {len(tests)} open-loop PWM steps; the map needs "
                        "steps at two or more levels (run ehb identify --bench for the "
                        "experiment, or pass --linear-input)")
    by_level: dict[float, list[float]] = {}
    for t in tests:
        by_level.setdefault(round(t.level, 6), []).append(t.slope)
    v = np.array(sorted(by_level))
    s = np.array([np.mean(by_level[x]) for x in v])
    s = np.maximum(s, 0.0)
    if s.max() <= 0.0:
        raise DataError(f"{name}: no step moved the pressure; nothing to map")
    s[s < dead_fraction * s.max()] = 0.0
    levels = ", ".join(f"{x:g}" for x in v)
    if v[-1] < 1.0:
        # extrapolate the last segment to full PWM so that f(1) = 1
        i = np.flatnonzero(s > 0)
        if i.size < 2:
            raise DataError(f"{name}: steps up to PWM {v[-1]:g} only; include full PWM (1.0)")
        slope = (s[i[-1]] - s[i[-2]]) / (v[i[-1]] - v[i[-2]])
        v = np.append(v, 1.0)
        s = np.append(s, s[-1] + slope * (1.0 - v[-2]))
    if not s[-1] > 0.0:
        # u = s / s(1) needs a positive slope at full PWM (measured or extrapolated)
        raise DataError(f"{name}: the response slope at full PWM comes out {s[-1]:.3g} "
                        f"(<= 0) from steps at PWM {levels}; "
                        "record a step at full PWM (1.0), or pass --linear-input")
    u = np.maximum.accumulate(s / s[-1])
    u = np.clip(u, 0.0, 1.0)
    u[-1] = 1.0
    if v[0] > 0.0:
        v = np.concatenate([[0.0], v])
        u = np.concatenate([[0.0], u])
    else:
        u[0] = 0.0
    return InputMap(v, u, name=name)


def estimate_motor_map(ds: Dataset, window_s: float = 0.2,
                       dead_fraction: float = 0.01) -> tuple[InputMap, list[StepTest]]:
    """The motor map from motor steps with the valve closed (Figure 5a, 6a)."""
    n = max(2, round(window_s / ds.dt_s))
    tests = []
    for k, level in find_steps(ds.motor_pwm, ds.valve_pwm, n):
        tests.append(StepTest(level, k, float(ds.pressure[k + n] - ds.pressure[k]) / window_s))
    return _map_from_slopes(tests, "motor map", dead_fraction), tests


def estimate_valve_map(ds: Dataset, window_s: float = 0.2, dead_fraction: float = 0.01,
                       floor_mpa: float = 0.3) -> tuple[InputMap, list[StepTest]]:
    """The valve map from valve steps with the motor off (Figure 5b, 6b), on ln y."""
    n = max(2, round(window_s / ds.dt_s))
    tests = []
    for k, level in find_steps(ds.valve_pwm, ds.motor_pwm, n):
        y0, y1 = ds.pressure[k], ds.pressure[k + n]
        if y0 > floor_mpa and y1 > floor_mpa:
            tests.append(StepTest(level, k, float(np.log(y0) - np.log(y1)) / window_s))
    return _map_from_slopes(tests, "valve map", dead_fraction), tests
