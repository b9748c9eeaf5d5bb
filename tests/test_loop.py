"""The closed loop: multi-rate scheduling, what the controller sees, the PID step,
plug-in plants through the plant contract."""

from __future__ import annotations

import numpy as np
import pytest

from ehb.control import PwmCommand
from ehb.control.base import PedalInput
from ehb.params import PlantParams
from ehb.plant import Plant, PlantReading, SensedPlant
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

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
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
    # eq 40's purpose (docs/model.md §16): fewer start-stops than the plain split range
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


class Lag:
    """A plant written from scratch: first-order lag, its reading the true pressure
    rounded to 0.01 MPa; optionally reports the true pressure and a current."""

    dt_s = 1e-3

    def __init__(self, report: bool = False) -> None:
        self.report = report
        self.steps: list[tuple[float, float]] = []

    def reset(self, pressure_mpa: float = 0.0) -> None:
        self.p = pressure_mpa
        self.steps.clear()

    def step(self, motor_pwm: float, valve_pwm: float) -> float | PlantReading:
        self.steps.append((motor_pwm, valve_pwm))
        self.p += self.dt_s / 0.05 * (20.0 * motor_pwm - self.p) - 0.01 * valve_pwm * self.p
        measured = round(self.p, 2)
        return PlantReading(measured, self.p, 30.0 * motor_pwm) if self.report else measured


def test_plug_in_plant_is_stepped_every_tick_and_its_reading_is_seen() -> None:
    plant, spy = Lag(), Spy(0.01)
    r = simulate(make_maneuver("step", duration_s=0.3), spy, plant=plant)
    assert len(plant.steps) == 300 and set(plant.steps) == {(0.6, 0.0)}
    # the controller saw the plant's own readings (no sensor added), the reset
    # pressure at t = 0
    k = np.arange(30) * 10
    np.testing.assert_array_equal([s[2] for s in spy.seen], r.pressure_measured[k])
    assert r.pressure_measured[0] == 0.0
    np.testing.assert_array_equal(r.pressure_measured[1:], np.round(r.pressure_measured[1:], 2))
    # a float reading is all it knows: pressure is the reading, the rest NaN
    np.testing.assert_array_equal(r.pressure, r.pressure_measured)
    assert np.all(np.isnan(r.motor_current)) and np.all(np.isnan(r.motor_speed))
    assert np.isnan(r.hydraulic_work_j)


def test_plug_in_plant_reports_true_pressure_and_current() -> None:
    r = simulate(make_maneuver("step", duration_s=0.3), Spy(0.01), plant=Lag(report=True))
    assert not np.array_equal(r.pressure, r.pressure_measured)
    np.testing.assert_allclose(r.pressure, r.pressure_measured, atol=0.005 + 1e-12)
    assert r.motor_current[0] == 0.0                    # at rest after the reset
    np.testing.assert_array_equal(r.motor_current[1:], 30.0 * 0.6)


def test_sensed_plant_through_the_contract_equals_the_library_loop() -> None:
    # The tick-by-tick path and the chunked path run the same plant and sensor;
    # with a noise-free sensor even the first reading agrees (0 MPa from rest),
    # so the runs agree to the last bit.
    p = PlantParams().replace(sensor={"pressure_noise_mpa": 0.0})
    m = make_maneuver("track")
    fast = simulate(m, make_controller("pid-dz", p), p, seed=4)
    plug = simulate(m, make_controller("pid-dz", p), plant=SensedPlant(p, seed=4))
    for name in ("pressure", "pressure_measured", "motor_pwm", "valve_pwm"):
        np.testing.assert_array_equal(getattr(plug, name), getattr(fast, name), err_msg=name)
    np.testing.assert_array_equal(plug.motor_current, fast.motor_current)


def test_library_plant_object_takes_the_fast_path(params: PlantParams) -> None:
    m = make_maneuver("step", duration_s=0.5)
    a = simulate(m, make_controller("pid", params), params, seed=2)
    b = simulate(m, make_controller("pid", params), seed=2, plant=Plant(params, compiled=False))
    np.testing.assert_allclose(b.pressure, a.pressure, rtol=1e-10, atol=1e-9)
    assert np.isfinite(b.hydraulic_work_j) and np.all(np.isfinite(b.motor_speed))
