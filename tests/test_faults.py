"""Faults: the spec parser, the faulty plant, the supervisor, the fallback and ``ehb faults``.

Reference values: the fallback pressure against the hand calculation of the
master-cylinder force balance (docs/model.md §22, linear P-V law, §5); the
watchdog's tick against ``ehb.rcp.safety.UnitSafety``'s 3-period rule; the
rest are known-effect checks of each fault on the plant's physics (a seized
pump builds no pressure, a stuck-open valve drains it), asserted on tick
indices, never on wall-clock time.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ehb.cli import main
from ehb.faults import Fault, FaultyPlant, MasterCylinder, parse_fault
from ehb.faults.fallback import fallback_table
from ehb.faults.matrix import MANEUVERS, fault_matrix, run_case
from ehb.params import PlantParams
from ehb.plant import SensedPlant
from ehb.sim.maneuvers import make_maneuver


# -- the spec -----------------------------------------------------------------
def test_parse_fault_reads_kind_time_and_argument() -> None:
    assert parse_fault("sensor-offset@1.5:-1") == Fault("sensor-offset", 1.5, -1.0)
    assert parse_fault(" leak@0 ") == Fault("leak", 0.0)
    assert parse_fault("leak@0").value == 2.0                  # the kind's default
    assert parse_fault("supply-sag@2:9").spec == "supply-sag@2:9"


@pytest.mark.parametrize(("text", "words"), [
    ("sensor-offset", "no '@'"),
    ("sensor-offset@soon", "not a number of seconds"),
    ("sensor-offset@1:big", "argument 'big' is not a number"),
    ("sensor-offsett@1", "unknown fault kind"),
    ("valve-stuck-open@1:3", "takes no argument"),
    ("supply-sag@1:20", "must lie in (6, 12]"),
    ("leak@-1", ">= 0"),
    ("leak@nan", ">= 0"),
])
def test_parse_fault_refuses_with_a_message_that_says_how(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=None) as exc:
        parse_fault(text)
    assert words in str(exc.value)
    assert "\n" not in str(exc.value)


# -- the faulty plant ---------------------------------------------------------
def _run(plant: FaultyPlant, motor: float, valve: float, n: int) -> np.ndarray:
    return np.array([plant.step(motor, valve) for _ in range(n)])


def test_seized_pump_builds_no_pressure_and_draws_stall_current() -> None:
    healthy = FaultyPlant(SensedPlant(seed=0), [])
    healthy.reset(2.0)
    seized = FaultyPlant(SensedPlant(seed=0), [Fault("motor-stall", 0.0)])
    seized.reset(2.0)
    h = _run(healthy, 1.0, 0.0, 300)
    s = _run(seized, 1.0, 0.0, 300)
    assert h[-1, 1] > 6.0                                   # true pressure rises
    assert abs(s[-1, 1] - 2.0) < 0.01                       # a seized pump pushes nothing
    v, r = PlantParams().motor.supply_voltage_v, PlantParams().motor.resistance_ohm
    assert s[-1, 2] == pytest.approx(v / r, rel=1e-6)       # stall current Vs/Rm


def test_stuck_open_valve_drains_and_stuck_closed_holds() -> None:
    opened = FaultyPlant(SensedPlant(seed=0), [Fault("valve-stuck-open", 0.0)])
    opened.reset(8.0)
    closed = FaultyPlant(SensedPlant(seed=0), [Fault("valve-stuck-closed", 0.0)])
    closed.reset(8.0)
    assert _run(opened, 0.0, 0.0, 500)[-1, 1] < 2.0         # drains with no command
    assert _run(closed, 0.0, 1.0, 500)[-1, 1] > 7.9         # holds at full command


def test_sensor_faults_change_the_reading_not_the_pressure() -> None:
    plant = FaultyPlant(SensedPlant(seed=3), [Fault("sensor-offset", 0.1, 1.0),
                                              Fault("sensor-nan", 0.3)])
    plant.reset(4.0)
    r = _run(plant, 0.0, 0.0, 400)
    before, offset, nan = r[:99], r[101:299], r[301:]
    assert np.all(np.abs(before[:, 0] - before[:, 1]) < 0.1)
    assert np.all(np.abs(offset[:, 0] - offset[:, 1] - 1.0) < 0.1)
    assert np.all(np.isnan(nan[:, 0])) and np.all(np.abs(nan[:, 1] - 4.0) < 0.05)  # leak only


def test_brown_out_cuts_the_motor_for_its_duration_only() -> None:
    plant = FaultyPlant(SensedPlant(seed=0), [Fault("brown-out", 0.1, 0.05)])
    plant.reset(1.0)
    current = _run(plant, 0.8, 0.0, 200)[:, 2]
    assert np.all(current[101:150] == 0.0)                  # no supply, no current
    assert current[99] > 10.0 and current[152] > 10.0       # before, and back after


def test_controller_loss_trips_the_unit_watchdog_after_three_periods() -> None:
    # commands stop at 0.105 s: the first missing command is tick 110, the unit's
    # safe state 3 periods (30 ticks) later, as ehb.rcp.safety.UnitSafety counts
    plant = FaultyPlant(SensedPlant(seed=0), [Fault("controller-loss", 0.105)],
                        fallback_after_s=0.1)
    plant.reset(0.0)
    _run(plant, 1.0, 0.0, 300)
    assert plant.unit_safe_tick == 140
    assert plant.fallback_tick == 240
    assert plant.safe_tick == 140


def test_physics_faults_need_the_library_plant() -> None:
    class Lag:
        dt_s = 1e-3

        def reset(self, pressure_mpa: float = 0.0) -> None:
            self.p = pressure_mpa

        def step(self, motor_pwm: float, valve_pwm: float) -> float:
            return self.p

    FaultyPlant(Lag(), [Fault("sensor-offset", 0.0)])           # reading faults: any plant
    with pytest.raises(ValueError, match="library plant"):
        FaultyPlant(Lag(), [Fault("leak", 0.0)])


# -- the fallback --------------------------------------------------------------
def _hand_pressure_pa(force_n: float) -> float:
    """Fp i_p eta = p A + F0 + k_s (s0 + C p / A), solved for p (docs/model.md §22)."""
    A = math.pi * 0.0222 ** 2 / 4.0                            # 22.2 mm bore
    C = 6e-5 / 1.5e8 + 4e-14                                   # Vw/beta + Ch (§4, §5)
    k_s, F0, s0 = 1500.0, 30.0, 1.5e-3
    return (force_n * 3.6 * 0.9 - F0 - k_s * s0) / (A + k_s * C / A)


@pytest.mark.parametrize("force_n", [300.0, 500.0])
def test_fallback_pressure_follows_the_pedal_force_as_the_hand_calculation(
        force_n: float) -> None:
    mc = MasterCylinder()
    assert mc.pressure_mpa(force_n) == pytest.approx(_hand_pressure_pa(force_n) * 1e-6,
                                                     abs=1e-5)
    row = {r["pedal_force_n"]: r for r in fallback_table()}[force_n]
    assert row["fallback_pressure_mpa"] < row["normal_pressure_mpa"]   # no boost


def test_plant_in_fallback_settles_at_the_master_cylinder_pressure() -> None:
    plant = FaultyPlant(SensedPlant(seed=0), [], pedal_force_n=lambda t: 500.0)
    plant.reset(8.0)
    plant.request_fallback()
    r = _run(plant, 1.0, 0.0, 60)                           # commands no longer act
    tau = MasterCylinder().lag_s()
    assert r[-1, 1] == pytest.approx(_hand_pressure_pa(500.0) * 1e-6, abs=1e-3)
    # first-order lag through the lines: after one tick, 1 - exp(-dt/tau) of the way
    p_mc = _hand_pressure_pa(500.0) * 1e-6
    # (the wheels start from the plant's pressure after that tick: 8 MPa less its leak)
    assert r[0, 1] == pytest.approx(8.0 + (p_mc - 8.0) * (1 - math.exp(-1e-3 / tau)), abs=1e-4)
    assert np.all(r[:, 2] == 0.0)


# -- detection and the matrix --------------------------------------------------
def test_no_false_alarm_and_a_nan_reading_found_at_its_first_sample() -> None:
    m = make_maneuver("step", 0.9)
    assert run_case(None, m).t_detect_s is None
    run = run_case(Fault("sensor-nan", 0.305), m)
    assert run.detector == "range"
    assert run.t_observable_s == pytest.approx(0.31)
    assert run.t_detect_s == pytest.approx(0.31)            # the first control sample
    assert run.t_safe_s == pytest.approx(0.31)
    assert run.t_fallback_s == pytest.approx(0.41)          # fallback_after_s later


def test_quick_matrix_subset_meets_the_targets_where_it_should() -> None:
    out = fault_matrix(quick=True, kinds=("motor-short", "valve-stuck-closed"),
                       maneuvers=("step",))
    assert out["false_alarms"] == 0
    by_kind = {c["kind"]: c for c in out["cases"]}
    # a shorted winding draws more than the stall current of its duty, and more than
    # eq 1 says for the healthy winding
    assert by_kind["motor-short"]["detector"] in ("current", "current-model", "current-turning")
    assert by_kind["motor-short"]["detection_time_s"] <= 0.03
    assert by_kind["motor-short"]["safe_time_s"] == 0.0
    # a closed valve in a pure apply is never seen: not observable, and said why
    assert by_kind["valve-stuck-closed"]["t_observable_s"] is None
    assert "not commanded" in by_kind["valve-stuck-closed"]["not_detectable_reason"]
    assert set(MANEUVERS) == {"step", "track", "pedal-fast-apply", "pedal-slow-release"}


def test_ehb_faults_writes_json_table_and_pngs(tmp_path, capsys) -> None:
    out = tmp_path / "f"
    assert main(["faults", "--out", str(out), "--json", "--quick", "--kind", "sensor-high",
                 "--maneuver", "step"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {"cases", "false_alarms"}
    case = data["cases"][0]
    assert set(case) >= {"fault", "maneuver", "detected", "detection_time_s", "safe_time_s",
                         "fallback_time_s", "max_pressure_error_mpa", "fallback_pressure_mpa",
                         "not_detectable_reason", "late_reason"}
    assert case["detected"] and case["not_detectable_reason"] is None
    assert case["late_reason"] is None                  # found at its first sample
    assert json.loads((out / "faults.json").read_text())["cases"] == data["cases"]
    assert (out / "step_sensor-high.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "sensor-high@0.3" in (out / "faults.txt").read_text()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]   # no temporaries left


def test_simulate_fault_flag_runs_and_refuses_bad_specs(capsys) -> None:
    assert main(["simulate", "--maneuver", "step", "--duration", "1", "--json",
                 "--fault", "valve-stuck-open@0.3"]) == 0
    faulty = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--maneuver", "step", "--duration", "1", "--json"]) == 0
    healthy = json.loads(capsys.readouterr().out)
    # the open valve bleeds what the PID pumps: 90 % of the step comes much later
    assert faulty["t90_s"] > healthy["t90_s"] + 0.3
    assert main(["simulate", "--fault", "sensor-offset@x"]) == 2
    assert "not a number of seconds" in capsys.readouterr().err


def test_fallback_pressure_trace_is_the_lagged_master_cylinder() -> None:
    """A force held from t = 0: p(t) = p_mc (1 - exp(-t/tau)), the exact solution of the
    first-order lag behind the lines (docs/model.md §22), sampled at the trace's steps."""
    from ehb.faults.fallback import MasterCylinder, fallback_pressure_mpa

    mc = MasterCylinder()
    t = np.arange(0.0, 0.3, 1e-3)
    p = fallback_pressure_mpa(t, np.full(t.size, 500.0))
    expect = mc.pressure_mpa(500.0) * (1.0 - np.exp(-t / mc.lag_s()))
    np.testing.assert_allclose(p, expect, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="1-D arrays of one length"):
        fallback_pressure_mpa(t, np.zeros(3))


def test_a_motor_stall_mid_apply_goes_to_the_fallback_at_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The below-fallback check (issue 14: no fault leaves the driver with less than the
    fallback): a stalled motor at 0.9 s of the fast apply is detected while the driver
    still presses for more, so the supervisor asks for the fallback at once instead of
    holding 0.1 s (which left the driver 0.97 MPa short for 78 ms); the driver is then
    never short by more than the check's tolerance. A fault the supervisor does not see
    in time shows the check can fail: valve 6 stuck open while the pump outpaces it, on
    a unit that does not report its valve driver's feedback (found then only by the
    pressure residual, 0.31 s late); with the feedback it is found at once."""
    from ehb.faults.matrix import BELOW_FALLBACK_TOL_MPA, QUICK_AFTER_S, case_row
    from ehb.sim.maneuvers import make_maneuver

    m = make_maneuver("pedal-fast-apply", 0.9 + QUICK_AFTER_S)
    nominal = run_case(None, m).result
    stall = case_row(run_case(Fault("motor-stall", 0.9), m), nominal)
    assert stall["detected"] and stall["fallback_time_s"] <= 0.02 + 1e-9
    assert stall["below_fallback_mpa"] < BELOW_FALLBACK_TOL_MPA
    found = case_row(run_case(Fault("valve-stuck-open", 0.9), m), nominal)
    assert found["detector"] == "valve-drive" and found["detection_time_s"] == 0.0
    assert found["below_fallback_mpa"] < BELOW_FALLBACK_TOL_MPA
    from ehb.rcp.unit_checks import ValveDriveCheck

    monkeypatch.setattr(ValveDriveCheck, "update", lambda self, commanded, drive: 0)
    leak = case_row(run_case(Fault("valve-stuck-open", 0.9), m), nominal)
    assert (not leak["detected"]) or leak["detection_time_s"] > 0.1    # late, if at all
    assert leak["below_fallback_mpa"] > 0.2


def test_the_unit_reports_its_supply_and_a_fault_changes_it_from_its_tick() -> None:
    """The supply voltage in the reading: the parameter set's 12 V while healthy; a sag to
    8 V from its tick on (``Plant.retune``); 0 V through a brown-out, then back."""
    sag = FaultyPlant(SensedPlant(seed=0), [Fault("supply-sag", 0.1, 8.0)])
    sag.reset(1.0)
    v = np.array([sag.step(0.5, 0.0).supply_v for _ in range(200)])
    assert np.all(v[:100] == PlantParams().motor.supply_voltage_v) and np.all(v[100:] == 8.0)
    out = FaultyPlant(SensedPlant(seed=0), [Fault("brown-out", 0.1, 0.05)])
    out.reset(1.0)
    v = np.array([out.step(0.5, 0.0).supply_v for _ in range(200)])
    assert np.all(v[100:150] == 0.0) and v[99] == 12.0 and np.all(v[151:] == 12.0)


@pytest.mark.parametrize("kind", ["supply-sag", "brown-out"])
def test_supply_faults_are_found_by_the_supply_check_at_the_first_sample(kind: str) -> None:
    """Below 0.8 of the identified supply (9.6 V; ``UNDERVOLTAGE_FRACTION``) the supervisor
    goes safe at the first control sample after the fault (0 ms from observable), where
    the pressure residuals never saw the sag (docs/faults.md, before the supply check)."""
    from ehb.faults.monitor import UNDERVOLTAGE_FRACTION

    assert UNDERVOLTAGE_FRACTION * PlantParams().motor.supply_voltage_v == pytest.approx(9.6)
    run = run_case(Fault(kind, 0.305), make_maneuver("step", 0.9))
    assert run.detector == "supply"
    assert run.t_observable_s == pytest.approx(0.31)
    assert run.t_detect_s == pytest.approx(0.31) and run.t_safe_s == pytest.approx(0.31)


def test_a_mild_sag_above_the_undervoltage_floor_is_not_a_supply_fault() -> None:
    """10 V is 0.83 of 12 V, above the 0.8 floor: the supply check stays quiet (the motor
    is then within the gain band the controllers are built for)."""
    run = run_case(Fault("supply-sag", 0.305, 10.0), make_maneuver("step", 0.9))
    assert run.detector != "supply"


def test_current_model_speed_is_the_exact_discrete_solution_of_eq_1() -> None:
    """The current model (eq 1 at no load, semi-implicit Euler at the 1 ms tick):
    w_k = w_ss (1 - (1 + dt/tau)^-k) exactly, with w_ss = (Cemf V/Rm - Tc)/(kf + Cemf^2/Rm)
    and tau = Jm/(kf + Cemf^2/Rm) (docs/model.md §2); the current is (V - Cemf w)/Rm."""
    from ehb.faults.monitor import MotorData

    p = PlantParams()
    md = MotorData.of(p, 0.01)
    m = p.motor
    v = 0.8 * m.supply_voltage_v
    damping = m.viscous_friction_nms + m.emf_constant_vs ** 2 / m.resistance_ohm
    w_ss = (m.emf_constant_vs * v / m.resistance_ohm - m.coulomb_friction_nm) / damping
    tau = m.inertia_kgm2 / damping
    w = 0.0
    for j in range(1, 31):
        w, current = md.advance(w, 0.8, 0.0)
        k = 10 * j
        expect = w_ss * (1.0 - (1.0 + p.solver.plant_dt_s / tau) ** -k)
        assert w == pytest.approx(expect, rel=1e-9)
        assert current == pytest.approx((v - m.emf_constant_vs * w) / m.resistance_ohm, rel=1e-9)
    # a rotor at rest below breakaway stays there and draws its stall current
    w, current = md.advance(0.0, 0.2, 0.0)
    assert w == 0.0 and current == pytest.approx(0.2 * m.supply_voltage_v / m.resistance_ohm)


def test_an_open_motor_circuit_in_track_is_found_by_the_current_model_at_once() -> None:
    """Motor open at 2.65 s of ``track`` (pressure rising): eq 1 predicts tens of amperes,
    the unit reports none; found at the first control sample (before the current model:
    60 ms, by the bounds check that waits for a steady duty)."""
    run = run_case(Fault("motor-open", 2.65), make_maneuver("track", 3.2))
    assert run.detector == "current-model"
    assert run.t_detect_s == pytest.approx(run.t_observable_s)


@pytest.mark.parametrize(("r_scale", "emf_scale"),
                         [(1.15, 1.1), (0.85, 1.1), (1.15, 0.9), (0.85, 0.9)])
def test_the_current_checks_tolerate_the_winding_data_they_state(r_scale: float,
                                                                 emf_scale: float) -> None:
    """The current model's bound (0.25 of the stall current) and the bounds check's
    (1.25 x the duty's stall current) are stated to cover a resistance off by 15 % and a
    back-EMF constant off by 10 %: the supervisor, built on the data sheet, runs a plant
    whose motor differs so, and nothing fires through a step (with the bounds check's
    former 1.1, R x0.85 and Cemf x0.9 gave a false alarm)."""
    from dataclasses import replace

    from ehb.faults.matrix import driver_force, supervised
    from ehb.sim.loop import simulate

    nominal = PlantParams()
    p = replace(nominal, motor=replace(nominal.motor,
                                       resistance_ohm=nominal.motor.resistance_ohm * r_scale,
                                       emf_constant_vs=nominal.motor.emf_constant_vs * emf_scale))
    m = make_maneuver("step")
    sup = supervised(None, nominal)
    plant = FaultyPlant(SensedPlant(p, 0), [], pedal_force_n=driver_force(m))
    sup.attach_unit(current_source=lambda: plant.last_reading.motor_current_a)
    simulate(m, sup, p, seed=0, plant=plant)
    assert sup.detection is None
