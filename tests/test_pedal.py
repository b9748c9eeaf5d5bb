"""The pedal side: eqs 19-24 by hand, the filters, brake assist, the pedal figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ehb.cli import main
from ehb.control import PedalInput, PwmCommand
from ehb.experiments import pedal_figures
from ehb.params import PlantParams
from ehb.pedal.assist import AssistSettings, BrakeAssist
from ehb.pedal.filters import KalmanFilter2, LevantDifferentiator, LevantSettings, run_filter
from ehb.pedal.pfs import PFSParams, fit_springs, vbb_force_data
from ehb.pedal.reference import GaussianMap, TableMap, travel_from_angle
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import make_controller


def test_eq22_by_hand() -> None:
    m = GaussianMap()
    # docs/model.md §19: 0.02 MPa at the 2 mm idle travel, about 8 MPa at 18 mm
    assert float(m(2.0)) == pytest.approx(8.35 * math.exp(-((2 - 18.73) / 8.98) ** 2) - 0.24)
    assert float(m(2.0)) == pytest.approx(0.02, abs=0.005)
    assert float(m(18.0)) == pytest.approx(8.05, abs=0.01)
    assert float(m(1.99)) == 0.0
    assert float(m(25.0)) == float(m(18.0))            # clamped at the top
    assert m.scalar(10.0) == pytest.approx(float(m(10.0)))
    t = TableMap(np.array([0.0, 2.0, 18.0]), np.array([0.0, 0.0, 8.0]))
    assert float(t(10.0)) == pytest.approx(4.0)
    with pytest.raises(ValueError):
        TableMap(np.array([0.0, 0.0]), np.array([0.0, 1.0]))


def test_eq21_by_hand() -> None:
    # travel = pi * lp * angle / 180: 60 mm lever, 10 degrees -> 10.47 mm
    assert float(travel_from_angle(10.0, 60.0)) == pytest.approx(math.pi * 60 * 10 / 180)


def test_pfs_stiffness_pieces_and_continuity() -> None:
    p = PFSParams(ka=40.0, kb=30.0, kc=70.0)
    k = p.stiffness(np.array([1.0, 5.0, 13.0]))
    np.testing.assert_allclose(k, [40 * 30 / 70, 30.0, 100.0])     # eq 20
    d = np.linspace(0.0, 18.0, 3601)
    f = p.force(d)
    # no jumps: no step larger than the steepest piece (the 0.5 mm idle travel to
    # the preload, 100 N/mm) allows over one 0.005 mm step
    assert np.max(np.abs(np.diff(f))) <= 101.0 * 18 / 3600
    assert float(p.force(0.5)) == pytest.approx(p.preload_n)


def test_fit_springs_recovers_known_springs() -> None:
    # known-parameter recovery: a PFS's own F-D curve gives its springs back
    truth = PFSParams(ka=45.0, kb=32.0, kc=80.0, preload_n=48.0)
    d = np.linspace(0.0, 18.0, 181)
    fitted, _ = fit_springs(d, truth.force(d))
    for name in ("ka", "kb", "kc", "preload_n"):
        assert getattr(fitted, name) == pytest.approx(getattr(truth, name), rel=1e-6)


def test_pfs_sized_from_the_vbb_curve() -> None:
    d, f = vbb_force_data()
    pfs, slopes = fit_springs(d, f)
    assert slopes[0] < slopes[1] < slopes[2]
    m = d > 0.5
    assert np.sqrt(np.mean((pfs.force(d[m]) - f[m]) ** 2)) < 8.0
    # the defaults of PFSParams are this fit
    assert pfs.ka == pytest.approx(PFSParams().ka, abs=0.1)


def test_levant_condition_by_hand() -> None:
    # lambda^2 (alpha - C) = 4 C (alpha + C) with alpha = 100, lambda = 44:
    # 4 C^2 + 2336 C - 193600 = 0  ->  C = 73.6
    s = LevantSettings()
    c_hand = (-2336 + math.sqrt(2336 ** 2 + 16 * 193600)) / 8
    assert s.admissible_C() == pytest.approx(c_hand, rel=1e-6)
    assert s.condition(70.0) and not s.condition(80.0)


def test_levant_converges_on_slow_signals_and_is_rate_limited() -> None:
    # f = 20 sin(t): |f''| <= 20 < C = 73.6, so eq 23 converges; sampled every
    # tau = 10 ms its derivative error is of order lambda sqrt(alpha) tau = 4.4 mm/s
    # (Levant 1998: accuracy O(tau^(1/2)) in the derivative, O(tau) in the signal)
    t = np.arange(0.0, 6.0, 0.01)
    x, v = run_filter(LevantDifferentiator(), 20.0 * np.sin(t))
    late = t > 2.0
    assert np.max(np.abs(v[late] - 20.0 * np.cos(t[late]))) < 44 * 10 * 0.01
    assert np.max(np.abs(x[late] - 20.0 * np.sin(t[late]))) < 0.1
    # a fast ramp (100 mm/s from rest): its speed rises at most alpha = 100 mm/s^2
    _, v = run_filter(LevantDifferentiator(), np.concatenate([np.zeros(10),
                                                              np.arange(50) * 1.0]))
    assert np.max(np.diff(v)) <= 100.0 * 0.01 + 1e-9


def test_kalman_tracks_a_constant_speed_exactly() -> None:
    t = np.arange(0.0, 3.0, 0.01)
    _, v = run_filter(KalmanFilter2(0.01, q=100.0, r=1e-3), 30.0 * t)
    assert abs(v[-1] - 30.0) < 1e-3


class Const:
    name, dt_s = "const", 0.01

    def reset(self) -> None:
        pass

    def step(self, t_s: float, ref: float, y: float, pedal=None) -> PwmCommand:
        return PwmCommand(0.2, 0.3)


def test_brake_assist_eq24() -> None:
    # eq 24: um = 1 while d1 > 10 mm/s and dmc > 8 mm
    ba = BrakeAssist(Const())
    full = PwmCommand(1.0, 0.0, brake_assist=True)
    assert ba.step(0.0, 5.0, 1.0, PedalInput(9.0, 15.0)) == full       # deep and fast
    assert ba.step(0.01, 5.0, 1.0, PedalInput(7.0, 15.0)) == PwmCommand(0.2, 0.3)  # shallow
    assert ba.step(0.02, 5.0, 1.0, PedalInput(9.0, 5.0)) == PwmCommand(0.2, 0.3)   # slow
    assert ba.step(0.03, 5.0, 1.0, None) == PwmCommand(0.2, 0.3)       # no pedal: never
    # the demand is met: stop (our addition, stop_at_reference) ...
    assert ba.step(0.04, 5.0, 5.1, PedalInput(9.0, 15.0)) == PwmCommand(0.2, 0.3)
    # ... for the rest of this stroke, even when the pressure dips below the demand
    assert ba.step(0.05, 5.0, 4.0, PedalInput(9.5, 14.0)) == PwmCommand(0.2, 0.3)
    # a new fast stroke (the condition was false in between) fires again
    assert ba.step(0.06, 5.0, 4.0, PedalInput(9.5, 5.0)) == PwmCommand(0.2, 0.3)
    assert ba.step(0.07, 5.0, 4.0, PedalInput(10.0, 15.0)) == full
    plain = BrakeAssist(Const(), AssistSettings(stop_at_reference=False))
    assert plain.step(0.0, 5.0, 5.1, PedalInput(9.0, 15.0)) == full


@pytest.mark.parametrize("maneuver", ["pedal-slow-apply", "pedal-slow-release",
                                      "pedal-fast-apply", "pedal-fast-release"])
def test_pedal_maneuvers_close_the_loop(maneuver: str, params: PlantParams) -> None:
    m = make_maneuver(maneuver)
    r = simulate(m, BrakeAssist(make_controller("gpc-dz", params)), params)
    assert r.pedal is not None and np.all(np.isfinite(r.pressure))
    # the reference comes from the measured, filtered travel through eq 22; the
    # filter's lag shows on the fast strokes
    gap = np.max(np.abs(r.pressure_ref - GaussianMap()(r.pedal.travel_true_mm)))
    assert gap < (2.0 if "fast" in maneuver else 0.3)
    assert r.pressure[0] == pytest.approx(r.pressure_ref[0])


def test_cli_pedal_json(capsys) -> None:
    assert main(["simulate", "--maneuver", "pedal-fast-apply", "--controller", "gpc-dz",
                 "--brake-assist", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pedal_start_s"] == pytest.approx(0.7)
    assert out["ba_trigger_s"] is not None and out["ba_trigger_s"] > out["pedal_start_s"]
    assert main(["simulate", "--maneuver", "pedal-slow-apply", "--controller", "pid",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ba_trigger_s"] is None
    assert main(["simulate", "--maneuver", "step", "--brake-assist"]) == 2
    assert "pedal maneuver" in capsys.readouterr().err


def _pedal_figure_values(figure: str, params: PlantParams, tmp_path) -> dict:
    """Run one pedal figure in quick mode; its files exist; its measured numbers."""
    exp = pedal_figures.FIGURES[figure](params, tmp_path, quick=True)
    assert exp.files and all((tmp_path / f).stat().st_size > 0 for f in exp.files)
    return exp.values


def test_fig10_pedal_feel_and_pd_curves(tmp_path, params: PlantParams) -> None:
    # the paper's Figure 10: the PFS sized from the VBB's F-D curve gives a similar
    # pedal feel; Figure 11: the VBB's slow and fast P-D curves are almost
    # identical, and the EHB's follows the map it is given (eq 22)
    v = _pedal_figure_values("10", params, tmp_path)
    _, force_n = vbb_force_data()
    full_mpa = float(GaussianMap()(18.0))             # eq 22 at full travel, about 8 MPa
    assert v["pfs_fit_rms_n"] < 0.03 * float(np.max(force_n))
    assert v["vbb_slow_fast_max_gap_mpa"] < 0.1 * full_mpa
    assert v["ehb_pd_rms_mpa"] < 0.05 * full_mpa


def test_fig16_brake_assist_overtakes_the_ehb_then_the_booster(tmp_path,
                                                                params: PlantParams) -> None:
    # the paper's Figure 16 (pedal from 0.7 s): with BA the pressure passes the
    # EHB without BA (0.84 s), then the vacuum booster (0.88 s). The order is
    # asserted; our times (about 0.99 s and 1.17 s) are later, as our LD is slower
    # to cross 10 mm/s (Figure 15), and are shown in the report
    v = _pedal_figure_values("16", params, tmp_path)
    assert v["pedal_start_s"] == pytest.approx(0.7)
    assert v["ba_trigger_s"] is not None and v["ba_trigger_s"] > v["pedal_start_s"]
    assert v["ba_over_no_ba_s"] is not None and v["ba_over_vbb_s"] is not None
    assert v["pedal_start_s"] < v["ba_over_no_ba_s"] <= v["ba_over_vbb_s"]
    # the panic stab shaped by the paper's timings (ehb.pedal.profiles): BA fires at
    # 0.8 s and passes the no-BA EHB at 0.84 s within 0.03 s; the VBB crossing (paper
    # 0.88 s) comes later here: at the trigger the LD travel is past 8 mm, where eq 22
    # already gives the VBB 1.8 MPa, and the pump adds nothing for its 50 ms delay
    panic = v["panic"]
    assert panic["ba_trigger_s"] == pytest.approx(0.80, abs=0.03)
    assert panic["ba_over_no_ba_s"] == pytest.approx(0.84, abs=0.03)
    assert panic["ba_over_vbb_s"] > 0.88 + 0.03
    # and the car stops shorter with BA than without, on both profiles (ehb.vehicle)
    stop = v["stopping_100_km_h"]
    for name in ("pedal-fast-apply", "pedal-panic-apply"):
        assert (stop[f"{name} EHB + BA"]["stopping_distance_m"]
                < stop[f"{name} EHB"]["stopping_distance_m"])
        # in the hydraulic fallback the same driver's force (266 N at 18 mm on the PFS)
        # on the unboosted master cylinder gives 2.13 MPa: the car still stops, far later
        fb = stop[f"{name} fallback"]
        assert fb["stopping_distance_m"] > 2.0 * stop[f"{name} EHB"]["stopping_distance_m"]
        assert 1.5 < fb["mean_fully_developed_decel_m_s2"] < 4.0


def test_fig24_slow_pedal_gpc_dz_against_pid(tmp_path, params: PlantParams) -> None:
    # the paper's Figures 24-27 (slow apply and release on the bench): the GPC
    # with dead zone starts the actuators less often than the PID, nearly no
    # overshoot (Figure 26), and the motor never starts during release (Figure 27)
    runs = _pedal_figure_values("24", params, tmp_path)["by_maneuver"]
    apply_, release = runs["pedal-slow-apply"], runs["pedal-slow-release"]
    for run in (apply_, release):
        assert run["gpc-dz"]["actuator_starts"] < run["pid"]["actuator_starts"]
    # "nearly no": within 0.1 MPa (five sigmas of the 20 kPa sensor noise), below the PID's
    assert apply_["gpc-dz"]["max_excess_mpa"] < min(0.1, apply_["pid"]["max_excess_mpa"])
    assert release["gpc-dz"]["motor_starts"] == 0


def test_fig13_brake_assist_threshold_and_the_measured_comparison(tmp_path,
                                                                  params: PlantParams) -> None:
    # the LD crosses 10 mm/s within 0.15 s of the pedal's start (paper: 0.1 s)
    exp = pedal_figures.fig13(params, tmp_path, quick=True)
    assert exp.values["ld_cross_delay_s"] <= 0.15
    # measured, not assumed: on this pedal model the Kalman filter tuned for the
    # least speed error (on another record) beats the LD with alpha = 100 in RMS,
    # because the LD's speed cannot rise faster than alpha mm/s^2 (see above)
    # (the paper's Figure 14 finds the LD the better of the two)
    assert exp.values["speed_rms_kf"] < exp.values["speed_rms_ld"]
    # the paper's own protocol (Figure 14b: the KF-filtered travel, differenced at
    # 100 Hz, with the KF tuned as a travel filter): noisier than the LD while the
    # pedal is held, as the paper finds, but in a stroke still closer to the true
    # speed than the LD, whose speed is rate-limited by alpha
    v = exp.values
    assert v["speed_noise_held_kf_diff"] > v["speed_noise_held_ld"]
    assert v["speed_rms_kf_diff"] < v["speed_rms_ld"]
    assert v["lag_kf_diff_s"] < v["lag_ld_s"]
