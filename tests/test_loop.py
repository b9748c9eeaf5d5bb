"""The closed loop: multi-rate scheduling, what the controller sees, the PID step."""

from __future__ import annotations

import numpy as np
import pytest

from ehb.control import PwmCommand
from ehb.params import PlantParams
from ehb.sim import MANEUVERS, compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import CONTROLLERS, make_controller


def test_pid_step_settles_within_2_percent(params: PlantParams) -> None:
    m = make_maneuver("step")
    r = simulate(m, make_controller("pid", params), params)
    met = compute_metrics(r, m)
    late = r.pressure[r.t > 1.0]
    assert np.all(np.abs(late - 8.0) < 0.02 * 8.0)
    assert met.settling_time_s is not None and met.settling_time_s < 1.0
    assert met.overshoot_pct is not None and met.overshoot_pct < 5.0
    assert met.t90_s is not None and met.t90_s < 0.35
    assert met.motor_starts >= 1 and met.energy_j > 0


class Spy:
    """Records what the loop hands to a controller."""

    name = "spy"

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.seen: list[tuple[float, float, float]] = []

    def reset(self) -> None:
        self.seen.clear()

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> PwmCommand:
        self.seen.append((t_s, pressure_ref_mpa, pressure_mpa))
        return PwmCommand(0.6, 0.0)


def test_controller_runs_at_its_rate_and_sees_only_the_sensor(params: PlantParams) -> None:
    spy = Spy(0.01)
    m = make_maneuver("step", duration_s=0.5)
    r = simulate(m, spy, params, seed=5)
    t = np.array([s[0] for s in spy.seen])
    np.testing.assert_allclose(t, np.arange(50) * 0.01)
    # the pressure it saw is the sensor's reading at that tick, not the true one
    k = np.round(t / r.dt_s).astype(int)
    np.testing.assert_array_equal([s[2] for s in spy.seen], r.pressure_measured[k])
    assert not np.array_equal(r.pressure_measured[k], r.pressure[k])
    np.testing.assert_allclose([s[1] for s in spy.seen], r.pressure_ref[k])
    # commands are held between controller ticks
    assert np.all(r.motor_pwm == 0.6)


def test_controller_period_must_be_whole_ticks(params: PlantParams) -> None:
    with pytest.raises(ValueError, match="whole multiple"):
        simulate(make_maneuver("step", duration_s=0.1), Spy(0.0105), params)


@pytest.mark.parametrize("maneuver", list(MANEUVERS))
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_maneuver_with_every_controller(maneuver: str, controller: str,
                                              params: PlantParams) -> None:
    m = make_maneuver(maneuver)
    r = simulate(m, make_controller(controller, params), params)
    assert r.t[-1] == pytest.approx(m.duration_s)
    assert np.all(np.isfinite(r.pressure)) and np.all(r.pressure >= 0.0)
    met = compute_metrics(r, m)
    # a step's RMS error is dominated by the jump itself (8 MPa for ~0.2 s)
    assert met.rms_error_mpa < (2.5 if m.is_step else 1.0)
    # the supervisor never commands motor and valve at once
    assert not np.any((r.motor_pwm > 0) & (r.valve_pwm > 0))


def test_dead_zone_cuts_actuator_starts(params: PlantParams) -> None:
    # eq 40's purpose (NOTES.md §10): fewer start-stops than the plain split range
    m = make_maneuver("track")
    plain = compute_metrics(simulate(m, make_controller("pid", params), params), m)
    dz = compute_metrics(simulate(m, make_controller("pid-dz", params), params), m)
    assert dz.motor_starts < plain.motor_starts
    assert dz.valve_switches < plain.valve_switches
    assert dz.energy_j < plain.energy_j


def test_slow_release_starts_from_initial_pressure(params: PlantParams) -> None:
    m = make_maneuver("slow-release")
    r = simulate(m, make_controller("pid-dz", params), params)
    assert r.pressure[0] == pytest.approx(7.0)
    assert compute_metrics(r, m).motor_starts == 0
