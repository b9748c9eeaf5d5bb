"""The supervisor's sensor-rate stuck check and its current check on a turning rotor.

References: the probability that two samples of the quantised Gaussian sensor repeat
is computed exactly with ``scipy.stats.norm`` (the sum over quantisation bins of the
squared bin probability) and against the sensor model's own draws; the rest are
known-effect checks of a fault, asserted on control samples and unit ticks, never
on wall-clock time.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm

from ehb.faults import Fault
from ehb.faults.matrix import run_case, supervised
from ehb.faults.thresholds import STUCK_FALSE_ALARM, MonitorSettings
from ehb.params import PlantParams
from ehb.plant.sensors import PressureSensor
from ehb.rcp.unit_checks import SampleRepeats
from ehb.sim.maneuvers import make_maneuver


def test_sample_repeats_counts_equal_samples_at_the_sensors_own_rate() -> None:
    c = SampleRepeats()
    seen = [c.update(v) for v in (1.0, 1.0, 1.0, 2.0, 2.0, math.nan, math.nan, 3.0, 3.0)]
    assert seen == [0, 1, 2, 0, 1, 0, 0, 0, 1]        # a reading that is not finite resets
    # a sensor sampled every other tick holds its value in between: not a repeat
    slow = SampleRepeats(ticks_per_sample=2)
    seen = [slow.update(v) for v in (1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0)]
    assert seen == [0, 0, 1, 1, 0, 0, 1, 1]
    slow.reset()
    assert slow.count == 0 and slow.update(2.0) == 0
    with pytest.raises(ValueError, match="ticks_per_sample"):
        SampleRepeats(0)


def test_repeat_probability_and_the_units_count_threshold() -> None:
    """The stuck checks' thresholds: the probability that ``n`` readings of one pressure
    land in one quantisation step, ``sum_j P_j^n`` (the worst pressure within a step),
    against scipy's normal CDF and, for two readings, the sensor model's own draws;
    ``n_stuck`` and ``n_stuck_samples`` are the least ``n`` below the budget (1e-6 per
    control sample; shared among the period's ten samples for the unit's count). The
    approximation ``p1^(n-1)``, ``p1 = res/(2 sigma sqrt(pi))``, was used before: it
    puts 8 equal samples at 3.5e-8 where they are 1.36e-7, above the count's budget."""
    from ehb.faults.thresholds import equal_run_probability

    p = PlantParams()
    s = p.sensor
    sigma, res = s.pressure_noise_mpa, s.pressure_resolution_mpa

    def exact(n: int) -> float:
        worst = 0.0
        for i in range(16):
            mu = res * i / 16
            j = np.arange(-40, 41)
            bins = norm.cdf((j + 0.5) * res, mu, sigma) - norm.cdf((j - 0.5) * res, mu, sigma)
            worst = max(worst, float(np.sum(bins ** n)))
        return worst

    for n in (2, 7, 8, 9):
        assert equal_run_probability(n, sigma, res) == pytest.approx(exact(n), rel=1e-9)
    assert equal_run_probability(8, sigma, res) == pytest.approx(1.36e-7, rel=0.01)
    sensor = PressureSensor(s, p.solver.plant_dt_s, np.random.default_rng(7))
    n = 200_000
    y = sensor.measure(np.full(n, 5.0))
    two = exact(2)
    assert abs(float(np.mean(y[1:] == y[:-1])) - two) < 5.0 * math.sqrt(two * (1 - two) / n)
    from ehb.faults.matrix import monitor_models

    models, rms, rms_w = monitor_models(p)
    st = MonitorSettings.derive(p, models.motor_model, models.valve_model, rms, rms_w)
    per_sample = STUCK_FALSE_ALARM / (s.pressure_rate_hz * models.motor_model.ts_s)
    k, m = st.n_stuck_samples, st.n_stuck
    assert exact(k) < per_sample <= exact(k - 1)
    assert exact(m) < STUCK_FALSE_ALARM <= exact(m - 1)
    assert (k, m) == (9, 8)         # 9 samples (9 ms) at the unit, 8 periods (70 ms)
    # a sensor whose noise is below its step: the run that clears the budget is long
    # (the former cap of p1 at 0.5 gave 25 samples, a false alarm in 3 % of periods)
    low = p.replace(sensor={"pressure_noise_mpa": 0.002})
    st_low = MonitorSettings.derive(low, models.motor_model, models.valve_model, rms, rms_w)
    k_low = st_low.n_stuck_samples
    assert k_low > 25
    assert equal_run_probability(k_low, 0.002, res) < per_sample
    assert equal_run_probability(k_low - 1, 0.002, res) >= per_sample


def test_a_dropout_in_the_slow_release_is_found_by_the_units_count_within_a_period(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The sensor gives no new sample from 1.5 s for 50 ms while the pressure falls
    slowly: the unit's count reaches 8 repeats (9 equal samples) by unit tick 1508, so
    the control sample of 1.51 s finds it. Where the unit does not report the count,
    the stuck check on the control samples needs 8 of them (70 ms, longer than the
    dropout) and nothing else fires."""
    from ehb.faults import FaultyPlant

    m = make_maneuver("pedal-slow-release", 1.7)
    run = run_case(Fault("sensor-dropout", 1.5), m)
    assert run.detector == "stuck"
    assert run.t_detect_s == pytest.approx(1.51)
    assert run.t_safe_s == pytest.approx(1.51)
    monkeypatch.setattr(FaultyPlant, "repeats_count", lambda self: math.nan)
    assert run_case(Fault("sensor-dropout", 1.5), m).t_detect_s is None


def test_a_seized_rotor_mid_rise_is_found_at_the_first_sample() -> None:
    """Stall at 0.3 s of ``step``, the motor turning at about half its duty's no-load
    speed: the current jumps to the duty's stall current, which a turning rotor cannot
    draw. Found at the first control sample after it (before: 100 ms later, when the
    bounds check had seen a steady duty for ``n_spin`` periods)."""
    run = run_case(Fault("motor-stall", 0.3), make_maneuver("step", 0.6))
    assert run.detector == "current-turning"
    assert run.t_observable_s == pytest.approx(0.31)
    assert run.t_detect_s == pytest.approx(0.31)


@pytest.mark.parametrize(("r_scale", "emf_scale"),
                         [(1.15, 1.1), (0.85, 1.1), (1.15, 0.9), (0.85, 0.9)])
@pytest.mark.parametrize("name", ["track", "pedal-fast-apply"])
def test_the_turning_check_tolerates_the_winding_data_it_states(r_scale: float,
                                                                emf_scale: float,
                                                                name: str) -> None:
    """The supervisor built on the data sheet, the plant's winding off by the stated
    15 % (resistance) and 10 % (back-EMF constant): nothing fires through maneuvers with
    restarts and a fast apply."""
    from ehb.faults import FaultyPlant
    from ehb.faults.matrix import driver_force
    from ehb.plant import SensedPlant
    from ehb.sim.loop import simulate

    nominal = PlantParams()
    p = replace(nominal, motor=replace(nominal.motor,
                                       resistance_ohm=nominal.motor.resistance_ohm * r_scale,
                                       emf_constant_vs=nominal.motor.emf_constant_vs * emf_scale))
    m = make_maneuver(name, 4.0 if name == "track" else None)
    sup = supervised(None, nominal)
    plant = FaultyPlant(SensedPlant(p, 0), [], pedal_force_n=driver_force(m))
    sup.attach_unit(current_source=lambda: plant.last_reading.motor_current_a,
                    repeats_source=plant.repeats_count)
    simulate(m, sup, p, seed=0, plant=plant)
    assert sup.detection is None


@pytest.mark.parametrize("duty", [0.05, 0.3, 0.55, 0.97])
def test_valve_drive_feedback_is_the_carriers_on_time(duty: float) -> None:
    """The share of each tick valve 6's driver has its coil on, summed over one 20 ms
    carrier period, is the latched duty times 20 ticks (the carrier of docs/model.md §7:
    the duty latched at the period's start, the coil on for duty x 20 ms); off at once
    on a zero command."""
    from ehb.plant import SensedPlant

    plant = SensedPlant(PlantParams())
    plant.reset(5.0)
    on = [plant.step(0.0, duty).valve_drive for _ in range(40)]
    assert sum(on[20:40]) == pytest.approx(duty * 20, abs=1e-9)
    assert sum(on[0:20]) == pytest.approx(duty * 20, abs=1e-9)
    # off at once: a zero command in the middle of a carrier period, where the coil of
    # a high duty is still on (tick 41 of a 0.97 duty is; the latched duty would keep it)
    plant.reset(5.0)
    for _ in range(41):
        plant.step(0.0, 0.97)
    assert plant.step(0.0, 0.97).valve_drive == 1.0
    assert plant.step(0.0, 0.0).valve_drive == 0.0


@pytest.mark.parametrize("name", ["step", "track", "pedal-fast-apply", "pedal-slow-release"])
def test_a_valve_driver_stuck_on_is_found_at_the_first_sample(name: str) -> None:
    """Valve 6's driver stuck on while commanded off: the unit's feedback says the coil
    is on; found at the first control sample after the fault (before the feedback: 10 to
    310 ms later, by the pressure checks)."""
    from ehb.faults.matrix import fault_time

    t = fault_time("valve-stuck-open", name)
    run = run_case(Fault("valve-stuck-open", t), make_maneuver(name, t + 0.2))
    assert run.detector == "valve-drive"
    assert run.t_detect_s == pytest.approx(run.t_observable_s)


def test_a_valve_driver_stuck_off_is_found_within_three_periods_of_its_command() -> None:
    """Valve 6's driver stuck off from 4.6 s of ``track``: nothing shows until the valve
    is commanded; then no tick of three periods has the coil on, where a healthy driver
    latches the duty within one 20 ms carrier period."""
    from ehb.faults.matrix import fault_time

    t = fault_time("valve-stuck-closed", "track")
    run = run_case(Fault("valve-stuck-closed", t), make_maneuver("track", t + 0.6))
    assert run.detector == "valve-drive"
    assert run.t_observable_s is not None
    assert 0.0 <= run.t_detect_s - run.t_observable_s <= 0.03 + 1e-9


def test_the_rise_checks_slope_and_its_spread_against_numpy() -> None:
    """``ls_slope`` is the degree-1 least-squares fit (``numpy.polyfit``); its spread
    over white noise is ``slope_std_per_noise`` times the noise (Monte Carlo, 20,000
    windows of 30 readings: within 3 % of it)."""
    from ehb.faults.monitor import ls_slope, slope_std_per_noise

    rng = np.random.default_rng(3)
    ys = list(2.0 + 0.004 * np.arange(30) + 0.02 * rng.standard_normal(30))
    assert ls_slope(ys) == pytest.approx(np.polyfit(np.arange(30), ys, 1)[0], rel=1e-12)
    w = rng.standard_normal((20_000, 30))
    slopes = np.polyfit(np.arange(30), w.T, 1)[0]
    assert np.std(slopes) == pytest.approx(slope_std_per_noise(30), rel=0.03)


@pytest.mark.parametrize("name", ["track", "pedal-slow-release"])
def test_a_drifting_sensor_is_found_where_the_motor_is_off_and_the_reading_climbs(
        name: str) -> None:
    """Drift of 0.5 MPa/s (reading high): the loop follows it and lets the true pressure
    sink. With the motor off nothing can raise the pressure, so a reading that climbs
    over 30 periods by more than six standard deviations of its slope is the sensor's.
    Before the rise check the drift was never found in ``track`` and 5.2 s late in the
    slow release, and it left the driver 1.25 and 0.71 MPa short of the fallback."""
    from ehb.faults.matrix import BELOW_FALLBACK_TOL_MPA, case_row, fault_time

    m = make_maneuver(name)
    nominal = run_case(None, m)
    assert nominal.t_detect_s is None
    row = case_row(run_case(Fault("sensor-drift", fault_time("sensor-drift", name)), m),
                   nominal.result)
    assert row["detector"] == "rise"
    assert row["below_fallback_mpa"] < BELOW_FALLBACK_TOL_MPA
    # later than 30 ms: the case says why
    assert row["detection_time_s"] > 0.03 and "six standard deviations" in row["late_reason"]


def test_valve_drive_check_counts_only_what_a_healthy_driver_never_does() -> None:
    """``ValveDriveCheck`` on hand-made ticks (carrier 20 ticks): a duty that waits up to
    20 ticks for the carrier's next start is healthy, 21 dark ticks commanded on are not;
    the coil on in a tick commanded off is not; feedback that is not finite breaks a
    dark run and leaves the check unknown until feedback comes."""
    from ehb.rcp.unit_checks import ValveDriveCheck

    c = ValveDriveCheck(20)
    assert math.isnan(c.value) and not c.known
    for _ in range(20):
        c.update(0.3, 0.0)                 # commanded on, the duty not latched yet
    c.update(0.3, 1.0)                     # the carrier starts: on
    c.update(0.0, 0.0)                     # commanded off, off
    assert c.count == 0 and c.value == 0.0
    for _ in range(21):
        c.update(0.3, 0.0)
    assert c.count == 1                    # the 21st dark tick
    c.update(0.0, 0.4)
    assert c.count == 2                    # on while commanded off
    c.reset()
    c.update(0.0, math.nan)
    assert not c.known and math.isnan(c.value)         # no feedback seen yet
    for _ in range(15):
        c.update(0.3, 0.0)
    c.update(0.3, math.nan)                # no feedback this tick: the dark run restarts
    for _ in range(15):
        c.update(0.3, 0.0)
    assert c.count == 0


def test_a_healthy_sensor_at_rest_builds_no_repeat_count() -> None:
    """At 0 MPa about half the readings clip to 0 and repeat; the unit counts only above
    its floor (3 sigma), so 600 s of a healthy sensor at rest (600,000 samples) never
    build a count near the stuck check's, wherever the reading it is read with comes
    from (on the real-time bench the count and the reading cross the bus in frames up
    to a period apart)."""
    from ehb.rcp.unit_checks import SampleRepeats

    p = PlantParams()
    sensor = PressureSensor(p.sensor, p.solver.plant_dt_s, np.random.default_rng(11))
    y = sensor.measure(np.zeros(600_000))
    assert np.mean(y == 0.0) > 0.4
    c = SampleRepeats.of(p, p.solver.plant_dt_s)
    assert max(c.update(float(v)) for v in y) <= 2
    raw = SampleRepeats()                  # no floor: the zeros would count
    assert max(raw.update(float(v)) for v in y[:20_000]) >= 8


def test_the_units_checks_need_the_hardware_they_judge() -> None:
    """A user's plant (a float reading, its own 200 Hz sample-and-hold) behind the bench's
    unit: the unit does not know its sensor, so it reports no count (NaN) and nothing
    fires (before: a false stuck at 0.88 s). The library plant at a 0.5 ms tick, the
    unit's parameters left at their default: the unit sizes its valve check from its
    own tick and the plant's carrier; the check runs (count 0) and nothing fires
    (before: a false valve-drive at 4.56 s of ``track``)."""
    import math as _m

    from ehb.plant import SensedPlant
    from ehb.rcp.run import run_lockstep

    class UserPlant:                       # returns a float, as the contract allows
        def __init__(self, inner: SensedPlant) -> None:
            self.inner, self.dt_s = inner, inner.dt_s     # (its insides are its own)

        def reset(self, pressure_mpa: float = 0.0) -> None:
            self.inner.reset(pressure_mpa)

        def step(self, motor_pwm: float, valve_pwm: float) -> float:
            return float(self.inner.step(motor_pwm, valve_pwm).pressure_mpa)

    slow = PlantParams().replace(sensor={"pressure_rate_hz": 200.0})
    sup = supervised(None, PlantParams())
    bench = run_lockstep(make_maneuver("step", 1.5), sup, PlantParams(),
                         plant=UserPlant(SensedPlant(slow, 0)))
    assert sup.detection is None and _m.isnan(sup.repeats_source())
    assert bench.unit.safe_state_entries == 0
    fast = PlantParams().replace(solver={"plant_dt_s": 5e-4})
    sup = supervised(None, PlantParams())
    run_lockstep(make_maneuver("track", 6.0), sup, PlantParams(), plant=SensedPlant(fast, 0))
    assert sup.detection is None and sup.drive_source() == 0.0


def test_a_detection_before_the_fault_is_a_false_alarm_not_a_fast_one() -> None:
    """A case whose detection comes before its fault keeps its negative detection time,
    is not counted as detected in time, and the targets list it (a false alarm in a
    fault run must not read as a fast detection)."""
    from ehb.faults.matrix import CaseRun, case_row, targets

    m = make_maneuver("step", 0.6)
    nominal = run_case(None, m).result
    run = run_case(Fault("sensor-nan", 0.405), m)
    early = CaseRun(run.result, run.fault, run.t_observable_s, 0.2, "rate", 0.2, 0.3)
    row = case_row(early, nominal)
    assert row["detection_time_s"] == pytest.approx(0.2 - run.t_observable_s)
    t = targets([row], 0)
    assert t["detected_in_time"] == 0 and t["detected_before_fault"] and not t["all_met"]
    assert targets([case_row(run, nominal)], 0)["detected_in_time"] == 1
