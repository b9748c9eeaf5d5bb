"""Metrics against python-control's step_info and hand counts."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ehb.params import PlantParams
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import make_controller
from ehb.sim.metrics import count_starts, overshoot, step_times


def _check_against_step_info(t: np.ndarray, y: np.ndarray, target: float) -> None:
    info = control.step_info(y, t, final_output=target)
    rise, settling, _ = step_times(t, y, 0.0, target)
    os_mpa, os_pct = overshoot(t, np.full_like(y, target) * (t > 0), y)
    assert os_pct == pytest.approx(info["Overshoot"], abs=1e-9)
    assert rise == pytest.approx(info["RiseTime"], abs=1e-12)
    assert settling == pytest.approx(info["SettlingTime"], abs=1e-12)


def test_second_order_step_against_step_info() -> None:
    # a textbook underdamped second-order system (zeta = 0.3, wn = 10 rad/s)
    sys = control.tf([100.0 * 8.0], [1.0, 6.0, 100.0])
    t = np.arange(0, 3.0, 1e-3)
    resp = control.step_response(sys, t)
    _check_against_step_info(resp.time, np.asarray(resp.outputs), 8.0)


def test_pid_step_against_step_info(params: PlantParams) -> None:
    # the same definitions on our closed-loop 8 MPa step (from the step instant)
    m = make_maneuver("step")
    r = simulate(m, make_controller("pid", params), params)
    k0 = int(round(m.step_time_s / r.dt_s))
    t, y = r.t[k0:] - r.t[k0], r.pressure[k0:]
    _check_against_step_info(t, y, 8.0)
    met = compute_metrics(r, m)
    info = control.step_info(y, t, final_output=8.0)
    assert met.overshoot_pct == pytest.approx(info["Overshoot"], abs=1e-9)
    assert met.rise_time_s == pytest.approx(info["RiseTime"], abs=1e-12)
    assert met.settling_time_s == pytest.approx(info["SettlingTime"], abs=1e-12)


def test_counts_by_hand() -> None:
    u = np.array([0, 0, 0.4, 0.5, 0, 0.3, 0, 0, 1.0, 1.0])
    assert count_starts(u) == 3
    assert count_starts(np.array([0.5, 0.0, 0.2])) == 2


def test_energy_and_errors_from_the_run(params: PlantParams) -> None:
    m = make_maneuver("track", duration_s=4.0)
    r = simulate(m, make_controller("pid-dz", params), params)
    met = compute_metrics(r, m)
    dt = r.dt_s
    assert met.energy_j == pytest.approx(np.sum(r.power_w[1:]) * dt)
    assert met.rms_error_mpa == pytest.approx(np.sqrt(np.mean((r.pressure_ref - r.pressure) ** 2)))
    assert met.motor_on_time_s == pytest.approx(np.count_nonzero(r.motor_pwm[:-1]) * dt)
    assert met.energy_j > met.hydraulic_work_j > 0.0


def _overshoot_numpy(t: np.ndarray, ref: np.ndarray, y: np.ndarray) -> tuple[float | None,
                                                                              float | None]:
    """The overshoot's definition (module docstring) in numpy calls, hold by hold:
    what the compiled scan must give to the bit."""
    from ehb.sim.metrics import _hold_ends_fn

    best_mpa = best_pct = None
    prev = float(ref[0])
    for i0, i1 in _hold_ends_fn(ref, max(2, round(0.3 / float(t[1] - t[0]))), 0.03):
        level = float(np.median(ref[i0:i1]))
        change, prev = level - prev, level
        if i0 == 0 or abs(change) < 0.2:
            continue
        os_mpa = max(0.0, float(np.max(np.sign(change) * (y[i0:i1] - level))))
        if best_mpa is None or os_mpa > best_mpa:
            best_mpa, best_pct = os_mpa, 100.0 * os_mpa / abs(change)
    return best_mpa, best_pct


def test_compiled_overshoot_is_the_numpy_definition_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 6.0, 1e-3)
    for trial in range(20):
        # holds of random levels and lengths (even and odd, so both medians), with
        # jitter on some (a pedal-derived reference) and a noisy response around them
        edges = np.sort(rng.integers(1, t.size, size=rng.integers(1, 8)))
        ref = np.zeros_like(t)
        for e in edges:
            ref[e:] = rng.uniform(0.0, 10.0)
        if trial % 2:
            ref += rng.normal(0.0, 0.004, t.size)
        y = ref + rng.normal(0.0, 0.3, t.size)
        if trial % 5 == 0:          # a NaN reading in a hold: numpy's max is NaN there
            y[rng.integers(edges[0], t.size, size=2)] = np.nan
        assert overshoot(t, ref, y) == _overshoot_numpy(t, ref, y)
    flat = np.full_like(t, 3.0)
    assert overshoot(t, flat, flat) == (None, None) == _overshoot_numpy(t, flat, flat)
    with pytest.raises(ValueError, match="on one grid"):
        overshoot(t, flat, flat[:-1])
