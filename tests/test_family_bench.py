"""The family benchmark (``ehb.experiments.family``, ``family_maneuvers``, ``family_table``).

Reference values: the aggregation against ``numpy.percentile`` on hand-made
numbers; the RMS after 1 s against a case worked out by hand; the "cannot
follow" flag against the slope a relay run measures on the same plant (full
motor PWM while the pressure is far below the reference), on a plant made
weak on purpose (low supply voltage) and on the default one; the end-to-end
run only for finiteness and the structure of what it returns (its numbers
are the benchmark's to report).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ehb.control.relay import Relay
from ehb.experiments.family import (
    CONTROLLERS,
    DESIGNED,
    VariantRun,
    aggregate,
    cannot_follow_counts,
    run_family,
    run_variant,
    stat,
)
from ehb.experiments.family_maneuvers import (
    METRICS,
    FamilyManeuver,
    cannot_follow,
    full_pwm_slope,
    full_pwm_time_s,
    maneuver_set,
    ramp_to,
    rms_after,
    run_metrics,
    sine_around,
)
from ehb.experiments.family_table import format_table, format_targets, targets, to_json
from ehb.params import PlantParams
from ehb.plant.family import variant
from ehb.results import SimResult
from ehb.sim import simulate
from ehb.sim.maneuvers import Maneuver, step


def _result(t: np.ndarray, ref: np.ndarray, y: np.ndarray) -> SimResult:
    z = np.zeros_like(t)
    return SimResult(t=t, pressure_ref=ref, pressure=y, pressure_measured=y, motor_pwm=z,
                     valve_pwm=z, motor_speed=z, motor_current=z, power_motor_w=z,
                     power_valve_w=z, valve_position=z, hydraulic_work_j=0.0,
                     dt_s=float(t[1] - t[0]), controller_dt_s=float(t[1] - t[0]),
                     maneuver="hand", controller="hand")


def test_rms_after_one_second_by_hand() -> None:
    # samples at t = 1.0, 1.5, 2.0 s have errors 1, -2, 3: sqrt((1 + 4 + 9) / 3)
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    ref = np.array([0.0, 0.0, 4.0, 4.0, 4.0])
    y = np.array([9.0, 9.0, 5.0, 2.0, 7.0])
    assert rms_after(_result(t, ref, y)) == pytest.approx(math.sqrt(14.0 / 3.0), rel=1e-15)
    # on a 1 ms grid built by arange, t = 1 s is in (float rounding of k * dt)
    t = np.arange(2001) * 1e-3
    e = np.where(t >= 1.0 - 1e-12, 0.5, 100.0)
    assert rms_after(_result(t, np.zeros_like(t), e)) == pytest.approx(0.5, rel=1e-12)
    assert math.isnan(rms_after(_result(t[:900], np.zeros(900), e[:900])))


def _hand_run(index: int, values: dict[str, float], follow_40: bool = True) -> VariantRun:
    per = {key: {m: v for m in METRICS} for key, v in values.items()}
    return VariantRun(index, {}, 50.0, {}, {"ramp-40": not follow_40},
                      {"relay": per}, {})


def test_aggregation_is_numpy_percentile_over_variants() -> None:
    rng = np.random.default_rng(12)
    vals = rng.uniform(0.0, 10.0, size=(7, 2))
    mans = (FamilyManeuver("step-8", "steps", step(8.0)),
            FamilyManeuver("ramp-40", "ramps", ramp_to(40.0), ramp_rate_mpa_s=40.0))
    # variant 2 cannot follow the 40 MPa/s ramp; variant 5's ramp run has a nan (not
    # applicable) overshoot
    runs = [_hand_run(i, {"step-8": vals[i, 0], "ramp-40": vals[i, 1]}, follow_40=i != 2)
            for i in range(7)]
    runs[5].metrics["relay"]["ramp-40"]["overshoot_pct"] = math.nan
    table = aggregate(runs, mans)
    assert list(table) == ["relay"]
    s = table["relay"]["step-8"]["energy_j"]
    p50, p95 = np.percentile(vals[:, 0], [50, 95])
    assert (s.p50, s.p95, s.max, s.n, s.excluded) == (p50, p95, vals[:, 0].max(), 7, 0)
    ramp = vals[[0, 1, 3, 4, 5, 6], 1]
    s = table["relay"]["ramp-40"]["motor_starts"]
    assert (s.p50, s.p95, s.max, s.n, s.excluded) == (
        np.percentile(ramp, 50), np.percentile(ramp, 95), ramp.max(), 6, 1)
    s = table["relay"]["ramp-40"]["overshoot_pct"]
    keep = vals[[0, 1, 3, 4, 6], 1]
    assert (s.p95, s.n) == (np.percentile(keep, 95), 5)
    assert cannot_follow_counts(runs) == {"ramp-40": 1}


def test_stat_of_nothing_and_of_infinities() -> None:
    assert stat([]).n == 0 and math.isnan(stat([]).p95)
    s = stat([1.0, math.inf, math.inf])       # runs that never reached 90 %: infinitely slow
    assert (s.p50, s.p95, s.max) == (math.inf, math.inf, math.inf)
    assert stat([2.0, 4.0]).p50 == 3.0


def test_full_pwm_slope_and_the_cannot_follow_flag() -> None:
    default = PlantParams()
    weak = default.replace(motor={"supply_voltage_v": 9.0,
                                  "resistance_ohm": 1.3 * default.motor.resistance_ohm})
    ramp40 = FamilyManeuver("ramp-40", "ramps", ramp_to(40.0), ramp_rate_mpa_s=40.0)
    ramp10 = FamilyManeuver("ramp-10", "ramps", ramp_to(10.0), ramp_rate_mpa_s=10.0)
    s_default, s_weak = full_pwm_slope(default), full_pwm_slope(weak)
    assert not cannot_follow(s_default, ramp40) and cannot_follow(s_weak, ramp40)
    assert not cannot_follow(s_weak, ramp10)
    assert not cannot_follow(0.0, FamilyManeuver("step-8", "steps", step(8.0)))
    # the relay runs the motor at full PWM until 0.2 MPa below a far reference: the
    # slope of its rise from 1 to 9 MPa is the full-PWM slope
    for params, slope in ((default, s_default), (weak, s_weak)):
        r = simulate(step(15.0, duration_s=1.5), Relay(), params)
        t1 = r.t[np.flatnonzero(r.pressure >= 1.0)[0]]
        t9 = r.t[np.flatnonzero(r.pressure >= 9.0)[0]]
        assert 8.0 / (t9 - t1) == pytest.approx(slope, rel=0.02)


def test_maneuver_set_is_the_issues_list() -> None:
    keys = [fm.key for fm in maneuver_set()]
    assert keys == ["step-2", "step-5", "step-8", "step-12", "staircase", "ramp-10",
                    "ramp-20", "ramp-40", "sine-0.5hz", "sine-1hz", "sine-2hz", "sine",
                    "pedal-slow-apply", "pedal-slow-release", "pedal-fast-apply",
                    "pedal-fast-release", "pedal-panic-apply"]
    ramp = ramp_to(20.0)
    assert ramp.reference(np.array([0.5, 0.75, 1.0, 2.5])) == pytest.approx([0, 5, 10, 10])
    s = sine_around(1.0)
    assert s.reference(np.array([0.5, 1.0, 1.25, 1.75])) == pytest.approx([0, 5, 7, 3])
    with pytest.raises(ValueError, match="amplitude"):
        sine_around(1.0, amplitude_mpa=6.0)


def test_run_metrics_on_a_step() -> None:
    params = PlantParams()
    fm = FamilyManeuver("step-8", "steps", step(8.0), t90_target_mpa=8.0)
    r = simulate(fm.maneuver, Relay(), params)
    m = run_metrics(r, fm, t90_full_s=0.5)
    assert set(m) == set(METRICS)
    assert m["t90_ratio"] == pytest.approx(0.228 / 0.5)    # the relay's t90 on this plant
    assert math.isnan(run_metrics(r, dataclasses.replace(fm, t90_target_mpa=None))["t90_ratio"])


def _step_2(y_hold: float = 2.094) -> tuple[np.ndarray, np.ndarray, np.ndarray, FamilyManeuver]:
    """A 2 MPa step at 0.1 s, 1.5 s at 1 ms, and a pressure held at ``y_hold`` from it."""
    t = np.arange(1501) * 1e-3
    return (t, np.where(t >= 0.1, 2.0, 0.0), np.where(t >= 0.1, y_hold, 0.0),
            FamilyManeuver("step-2", "steps", step(2.0, duration_s=1.5)))


def test_overshoot_as_read_takes_the_sensor_zero_error_out() -> None:
    # exact case: a 2 MPa step held perfectly on the reading of a sensor 0.094 MPa low
    # (a zero below 0, unseen at rest): the true pressure sits 0.094 MPa, 4.7 % of the
    # step, above the reference; what the controller reads sits on it
    t, ref, y, fm = _step_2()
    m = run_metrics(_result(t, ref, y), fm, sensor_offset_mpa=-0.094)
    assert m["overshoot_pct"] == pytest.approx(4.7, abs=1e-9)
    assert m["overshoot_seen_pct"] == pytest.approx(0.0, abs=1e-9)
    same = run_metrics(_result(t, ref, y), fm)          # no zero error: the same number
    assert same["overshoot_seen_pct"] == pytest.approx(same["overshoot_pct"], abs=1e-12)
    # the sensor clips at 0: back at rest after a hold at 2 MPa it reads 0, not -0.094,
    # so the release into the hold at 0 shows no overshoot past it; a zero the
    # controller subtracts (0.094 MPa, read high) is taken off the reading the same way
    ref2 = np.where((t >= 0.1) & (t < 0.8), 2.0, 0.0)
    y2 = np.where((t >= 0.1) & (t < 0.8), 2.094, 0.0)
    down = FamilyManeuver("stair", "staircase", Maneuver(
        "stair", np.array([0.0, 0.1, 0.1, 0.8, 0.8]), np.array([0.0, 0.0, 2.0, 2.0, 0.0]),
        1.5))
    m = run_metrics(_result(t, ref2, y2), down, sensor_offset_mpa=-0.094)
    assert m["overshoot_seen_pct"] == pytest.approx(0.0, abs=1e-9)
    m = run_metrics(_result(t, ref2, ref2), down, sensor_offset_mpa=0.094,
                    sensor_zero_mpa=0.094)
    assert m["overshoot_seen_pct"] == pytest.approx(0.0, abs=1e-9)
    m = run_metrics(_result(t, ref2, ref2), down, sensor_offset_mpa=0.094)
    assert m["overshoot_seen_pct"] == pytest.approx(4.7, abs=1e-9)     # not subtracted
    with pytest.raises(ValueError, match="sensor_offset_mpa"):
        run_metrics(_result(t, ref, y), fm, sensor_offset_mpa=math.nan)


def test_the_overshoot_floor_is_what_a_reading_on_the_reference_leaves() -> None:
    # exact case, as above: a sensor 0.094 MPa low that the controller does not
    # subtract holds the true pressure 0.094 MPa (4.7 % of a 2 MPa step) above the
    # reference when its reading sits on it, whatever the run did; the run held
    # perfectly on the reading meets that floor exactly
    t, ref, y, fm = _step_2()
    m = run_metrics(_result(t, ref, y), fm, sensor_offset_mpa=-0.094)
    assert m["overshoot_floor_pct"] == pytest.approx(4.7, abs=1e-9)
    assert m["overshoot_floor_pct"] == pytest.approx(m["overshoot_pct"], abs=1e-9)
    # the run does not move it: a run 0.3 MPa over has the same floor, and so has one
    # that settles 0.05 MPa short (inside a dead zone), whose overshoot is below it
    for y_hold in (2.3, 1.95):
        other = run_metrics(_result(*_step_2(y_hold)[:3]), fm, sensor_offset_mpa=-0.094)
        assert other["overshoot_floor_pct"] == pytest.approx(4.7, abs=1e-9)
    assert other["overshoot_pct"] < other["overshoot_floor_pct"]
    # half of it subtracted: half the floor; a sensor that reads high holds the
    # pressure low, and a zero subtracted whole leaves none
    m = run_metrics(_result(t, ref, y), fm, sensor_offset_mpa=-0.094, sensor_zero_mpa=-0.047)
    assert m["overshoot_floor_pct"] == pytest.approx(2.35, abs=1e-9)
    for offset, zero in ((0.05, 0.0), (-0.094, -0.094), (0.0, 0.0)):
        m = run_metrics(_result(t, ref, y), fm, sensor_offset_mpa=offset, sensor_zero_mpa=zero)
        assert m["overshoot_floor_pct"] == pytest.approx(0.0, abs=1e-9)


def test_each_run_is_judged_on_what_its_controller_reads(monkeypatch) -> None:
    # design variant 7 of 'wide' reads 0.086 MPa at rest: the designed controller
    # measures that zero on its bench record and subtracts it, the PID and the relay
    # subtract nothing; each run's reading is judged with the sensor's offset and the
    # controller's own correction
    import ehb.experiments.family as fam

    seen: dict[str, tuple[float, float]] = {}
    real = fam.run_metrics

    def spy(result, fm, t90_full_s=None, sensor_offset_mpa=0.0, sensor_zero_mpa=0.0):
        seen[result.controller] = (sensor_offset_mpa, sensor_zero_mpa)
        return real(result, fm, t90_full_s, sensor_offset_mpa, sensor_zero_mpa)

    monkeypatch.setattr(fam, "run_metrics", spy)
    offset = variant("wide", 7, split="design").params.sensor.pressure_offset_mpa
    assert offset > 0.05
    fm = FamilyManeuver("step-2", "steps", step(2.0, duration_s=1.0))
    run = run_variant(7, maneuvers=(fm,), controllers=(DESIGNED, "pid-dz", "relay"),
                      split="design")
    assert not run.errors
    assert seen["pid-dz"] == seen["relay"] == (offset, 0.0)
    designed = next(v for k, v in seen.items() if k not in ("pid-dz", "relay"))
    assert designed[0] == offset and abs(designed[1] - offset) < 0.02


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="whole number >= 1"):
        run_family(0)
    with pytest.raises(ValueError, match="workers"):
        run_family(1, workers=0)
    with pytest.raises(ValueError, match="unknown plant family"):
        run_family(1, family="nope")
    with pytest.raises(ValueError, match="unknown benchmark controller"):
        run_variant(0, controllers=("gpc",))
    with pytest.raises(ValueError, match="unknown split"):
        run_family(1, split="tune")


def test_the_design_split_runs_the_design_variants() -> None:
    # split="design" (bench/family.py --split design, for tuning) runs variant i of the
    # design stream, the benchmark's default the held-out one: the full-PWM t90 each run
    # is judged against is that of the plant drawn by ehb.plant.family.variant
    mans = tuple(fm for fm in maneuver_set() if fm.key == "step-5")
    runs = {split: run_variant(0, maneuvers=mans, controllers=("relay",), split=split)
            for split in ("design", "eval")}
    for split, run in runs.items():
        params = variant("wide", 0, split=split).params
        assert run.t90_full_s["step-5"] == full_pwm_time_s(params, 0.9 * 5.0)
        assert run.draws == dict(variant("wide", 0, split=split).draws)
    assert runs["design"].draws != runs["eval"].draws
    assert run_variant(0, maneuvers=mans, controllers=("relay",)).draws == runs["eval"].draws


@pytest.mark.slow
def test_one_variant_end_to_end() -> None:
    # evaluation variant 2: bench -> identification -> ehb.design -> runs, 2 short maneuvers
    mans = tuple(fm for fm in maneuver_set() if fm.key in ("step-8", "ramp-40"))
    run = run_variant(2, maneuvers=mans)
    assert run.errors == {}
    assert set(run.metrics) == set(CONTROLLERS)
    for name in CONTROLLERS:
        assert set(run.metrics[name]) == {"step-8", "ramp-40"}
        for key, m in run.metrics[name].items():
            assert all(math.isfinite(m[k]) for k in METRICS if (k, key) != ("t90_ratio",
                                                                             "ramp-40")), m
            assert m["motor_starts"] >= 1 and m["energy_j"] > 0
    assert math.isfinite(run.t90_full_s["step-8"]) and set(run.cannot_follow) == {"ramp-40"}
    # the relay rises as fast as the plant can: its t90 is the full-PWM one
    assert run.metrics["relay"]["step-8"]["t90_ratio"] == pytest.approx(1.0, abs=0.03)
    table = aggregate([run], mans)
    text = format_table(table) + format_targets(table)
    assert DESIGNED in text and "relay" in text
    assert [t.metric for t in targets(table)][0].startswith("overshoot")
    js = to_json([run], table, cannot_follow_counts([run]), {"date_utc": "x"})
    assert js["table"]["relay"]["step-8"]["energy_j"]["n"] == 1


def test_targets_by_hand() -> None:
    # every metric of every maneuver: 0.1 for the designed GPC, 1.0 for pid-dz, 10 for
    # the relay, on three variants; the limits of issue 13 decide by hand which are met
    level = {DESIGNED: 0.1, "pid-dz": 1.0, "relay": 10.0}
    mans = maneuver_set()
    runs = [VariantRun(i, {}, 50.0, {}, {}, {c: {fm.key: {m: v for m in METRICS}
                                               for fm in mans} for c, v in level.items()})
            for i in range(3)]
    rows = targets(aggregate(runs))
    yes, no = True, False
    #                  designed, pid-dz, relay
    expected = {"overshoot": (yes, yes, no),                 # <= 1 % (max <= 2 %)
                "  the same, as read": (yes, yes, no),       # the same limits
                "  its floor": (yes, yes, no),               # the same limits
                "t90 / full-PWM": (yes, yes, no),            # <= 1.15
                "RMS error after 1 s, 1 Hz": (yes, no, no),  # <= 0.20 MPa
                "RMS error after 1 s, `sine`": (yes, no, no),
                "RMS error after 1 s, ramps": (yes, no, no),
                "motor starts": (yes, yes, no),              # <= pid-dz's
                "valve switches": (yes, yes, no)}            # <= 10 / 5
    assert len(rows) == len(expected)
    for row, (start, met) in zip(rows, expected.items(), strict=True):
        assert row.metric.startswith(start)
        assert tuple(row.met[c] for c in level) == met, row
        assert row.informative == start.startswith("  ")   # explains, not a target
    text = format_targets(aggregate(runs))
    for head in ("  the same", "  its floor"):
        line = next(line for line in text.splitlines() if line.startswith(head))
        assert " ok" not in line
    assert " ok" in text
    motor = next(t for t in targets(aggregate(runs)) if t.metric.startswith("motor"))
    assert motor.value == {DESIGNED: 0.0, "pid-dz": 0.0, "relay": float(len(mans))}


def test_a_run_saved_without_a_metric_counts_as_missing_it() -> None:
    # a run recorded before overshoot_floor_pct existed aggregates; that metric counts
    # it as missing, every other metric takes it as before
    mans = tuple(fm for fm in maneuver_set() if fm.key == "step-2")
    full = {m: 1.0 for m in METRICS}
    old = {m: 2.0 for m in METRICS if m != "overshoot_floor_pct"}
    runs = [VariantRun(i, {}, 50.0, {}, {}, {"relay": {"step-2": h}})
            for i, h in enumerate((full, old))]
    cell = aggregate(runs, mans)["relay"]["step-2"]
    assert cell["overshoot_floor_pct"].n == 1 and cell["overshoot_floor_pct"].missing == 1
    assert cell["overshoot_pct"].n == 2 and cell["overshoot_pct"].max == 2.0


def test_a_failed_variant_loses_nothing_else(monkeypatch: pytest.MonkeyPatch) -> None:
    import ehb.experiments.family as fam

    def fake(index: int, family: str, maneuvers: object, split: str = "eval") -> VariantRun:
        if index == 1:
            raise RuntimeError("worker lost")
        return _hand_run(index, {"step-8": 1.0})

    monkeypatch.setattr(fam, "run_variant", fake)
    runs = run_family(3)
    assert [r.index for r in runs] == [0, 1, 2]
    assert runs[1].errors == {"variant": "RuntimeError: worker lost"} and not runs[1].metrics
    s = aggregate(runs, (FamilyManeuver("step-8", "steps", step(8.0)),))["relay"]["step-8"]
    assert (s["energy_j"].n, s["energy_j"].missing) == (2, 1)


def test_a_subset_of_controllers_builds_only_those() -> None:
    # without the designed GPC there is no bench, no identification and no design
    mans = tuple(fm for fm in maneuver_set() if fm.key == "step-5")
    run = run_variant(0, maneuvers=mans, controllers=("relay", "pid-dz"))
    assert set(run.metrics) == {"relay", "pid-dz"} and run.errors == {}
    assert run.metrics["relay"]["step-5"]["t90_ratio"] == pytest.approx(1.0, abs=0.03)


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_numbers_as_one_process() -> None:
    """``workers=2``: one task per variant on a local dask cluster (the engine of ehb
    sweep); the same variants in one process give the same numbers, in index order."""
    mans = tuple(fm for fm in maneuver_set() if fm.key in ("step-5",))
    one = run_family(2, workers=1, maneuvers=mans)
    two = run_family(2, workers=2, maneuvers=mans)
    assert [r.index for r in two] == [0, 1]
    assert [r.metrics for r in two] == [r.metrics for r in one]
    assert all(r.errors == {} for r in two)
