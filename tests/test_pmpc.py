"""Physical-model predictive control (``ehb.control.pmpc``)."""

from __future__ import annotations

import numpy as np
import pytest

from ehb.control.base import Controller
from ehb.control.pmpc import PhysicalMPC, PmpcSettings, _choose, _choose_fn, predict_reference
from ehb.control.prediction import PredictionSettings
from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant.embed import kernel_arrays
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import make_controller

TAU = np.arange(1, 101) * 0.001


def test_prediction_continues_a_parabola_and_a_line_exactly() -> None:
    # exact solutions: a parabola and a line through the window are their own continuation
    t = (np.arange(20) - 19) * 0.01
    par = 2.0 + 3.0 * t - 20.0 * t ** 2
    assert np.allclose(predict_reference(par, 0.01, TAU), 2.0 + 3.0 * TAU - 20.0 * TAU ** 2)
    line = 1.0 + 10.0 * t
    assert np.allclose(predict_reference(line, 0.01, TAU), 1.0 + 10.0 * TAU)


def test_prediction_holds_a_step_and_ignores_quantisation() -> None:
    # a step is a jump: the new value is held (no ramp that goes on)
    step = np.array([0.0] * 15 + [8.0] * 5)
    assert np.allclose(predict_reference(step, 0.01, TAU), 8.0)
    # a held pedal reference that toggles by one quantisation step (0.07 MPa): the fits
    # do not describe it (RMS residual 0.013 MPa and more), the two secants disagree or
    # are small; the prediction stays within that step (a parabola through the newest
    # nine samples went 1.1 MPa above it, 0.1 s ahead)
    for k in range(1, 9):
        hold = np.array([3.705] * (20 - k) + [3.776] * k)
        p = predict_reference(hold, 0.01, TAU)
        assert np.all(np.abs(p - 3.74) < 0.15), (k, p[-1])
    # a 1 Hz, +-2 MPa sine at its trough is smooth enough for the parabola (residual
    # below fit_tol_mpa): 0.1 s ahead it is off by about the third-order term
    # A w^3 tau^3 / 6 = 0.083 MPa, where the line of a rate-only prediction is off by
    # the second-order one, A w^2 tau^2 / 2 = 0.39 MPa
    t = (np.arange(20) - 19) * 0.01
    sine = 5.0 + 2.0 * np.sin(2 * np.pi * (0.8 + t))
    truth = 5.0 + 2.0 * np.sin(2 * np.pi * (0.8 + TAU))
    err = np.abs(predict_reference(sine, 0.01, TAU) - truth)
    w = 2 * np.pi
    assert err[-1] < 2.0 * w ** 3 * 0.1 ** 3 / 6
    assert err[-1] < 0.25 * 2.0 * w ** 2 * 0.1 ** 2 / 2
    # never below 0
    assert predict_reference(np.linspace(0.5, 0.0, 20), 0.01, TAU).min() == 0.0


def test_the_compiled_choice_is_the_python_one() -> None:
    # the numba twin and the plain Python of _choose pick the same candidate, from the
    # same state, across rising, falling and held references
    p = PlantParams()
    model, work = Plant(p), Plant(p)
    model.advance(0.8, 0.0, 300)
    model.advance(0.0, 0.0, 300)        # run up, then held: the coast is over
    trace = PlantTrace(120)
    cm = np.array([0.0, 0.3, 0.6, 1.0, 0.0, 0.0])
    cv = np.array([0.0, 0.0, 0.0, 0.0, 0.2, 0.6])
    y = model.pressure_mpa
    chosen = []
    for fut in (y + 30.0 * TAU[:80], y - 10.0 * TAU[:80], np.full(80, y)):
        picks = []
        for fn in (_choose, _choose_fn):
            P, X, bq0, bx0, _ = kernel_arrays(model, trace)
            _, Xw, bq, bx, out = kernel_arrays(work, trace)
            picks.append(int(fn(P, X, bq0, bx0, Xw, bq, bx, out, cm, cv, fut, 80, 10, 0.0,
                                0.0, 0.0, 0.002, 0.002, 0.001, 0.05, 0.05, 0.05, 0.05, 0.0)))
        assert picks[0] == picks[1]
        chosen.append(picks[0])
    # rising fast: the motor at full PWM; falling: the valve; held: both off
    assert chosen[0] == 3 and cv[chosen[1]] > 0.0 and chosen[2] == 0, chosen
    # the latch: a running motor (m_prev 0.3) on a held reference it is just below
    # stays on; an open valve on a reference just above the pressure stays open; and the
    # single candidate of a valve held between carrier periods
    for fut, m_prev, v_prev, cands in ((np.full(80, y + 0.03), 0.3, 0.0, (cm, cv)),
                                       (np.full(80, y - 0.03), 0.0, 0.2, (cm, cv)),
                                       (np.full(80, y - 1.0), 0.0, 0.2,
                                        (np.array([0.0]), np.array([0.2])))):
        picks = []
        for fn in (_choose, _choose_fn):
            P, X, bq0, bx0, _ = kernel_arrays(model, trace)
            _, Xw, bq, bx, out = kernel_arrays(work, trace)
            picks.append(int(fn(P, X, bq0, bx0, Xw, bq, bx, out, cands[0], cands[1], fut, 80,
                                10, 0.0, m_prev, v_prev, 0.002, 0.002, 0.001, 0.05, 0.05,
                                0.05, 0.05, 0.0)))
        assert picks[0] == picks[1]
        if m_prev > 0.0:
            assert cands[0][picks[0]] > 0.0          # latched on, inside the band
        elif len(cands[0]) > 1:
            assert cands[1][picks[0]] > 0.0
        else:
            assert picks[0] == 0


def test_the_coast_check_stops_the_motor_where_its_coast_reaches_the_reference() -> None:
    # the motor running at full PWM mid-rise on a held reference: the tail (both off for
    # 0.1 s after the horizon) shows the coast each candidate commits to. The choice,
    # compiled and plain, is a motor level whose coast after one period stays at or
    # below the reference, or off; without the tail the horizon alone (where every
    # level still reads below the reference) picks a level that coasts past it
    p = PlantParams()
    model, work = Plant(p), Plant(p)
    model.advance(1.0, 0.0, 120)             # full PWM from rest for 0.12 s
    trace = PlantTrace(200)
    cm = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    cv = np.zeros(6)

    def coast_peak(level: float) -> float:
        m = Plant(p)
        m.advance(1.0, 0.0, 120)
        m.advance(level, 0.0, 10)
        return float(np.max(m.advance(0.0, 0.0, 190).pressure_mpa))

    target = coast_peak(0.6) - 0.01     # between the coasts of 0.4 and 0.6 PWM
    assert coast_peak(0.4) < target
    fut = np.full(200, target)
    picks = {}
    for n_fut, fn in ((200, _choose), (200, _choose_fn), (60, _choose)):
        P, X, bq0, bx0, _ = kernel_arrays(model, trace)
        _, Xw, bq, bx, out = kernel_arrays(work, trace)
        i = int(fn(P, X, bq0, bx0, Xw, bq, bx, out, cm, cv, fut[:n_fut], 60, 10, 0.0, 1.0,
                   0.0, 0.002, 0.002, 0.001, 0.05, 0.05, 0.05, 0.05, 0.0))
        picks[(n_fut, fn)] = i
        if n_fut > 60:
            assert cm[i] <= 0.4, (fn, cm[i])
        else:
            assert coast_peak(cm[i]) > target, cm[i]
    assert picks[(200, _choose)] == picks[(200, _choose_fn)]
    # a margin below 0 on a held reference: the coast is aimed that far short of it
    for margin in (-0.05, -0.2):
        P, X, bq0, bx0, _ = kernel_arrays(model, trace)
        _, Xw, bq, bx, out = kernel_arrays(work, trace)
        i = int(_choose_fn(P, X, bq0, bx0, Xw, bq, bx, out, cm, cv, fut, 60, 10, 0.0, 1.0,
                           0.0, 0.002, 0.002, 0.001, 0.05, 0.05, 0.05, 0.05, margin))
        assert cm[i] == 0.0 or coast_peak(cm[i]) <= target + margin, (margin, cm[i])


def test_a_corner_of_a_straight_reference_is_seen_two_samples_after_it() -> None:
    # a 20 MPa/s ramp that stops at 10 MPa (the family's ramp-20): two samples after the
    # corner the newest three lie on the held line and the ones before on the ramp, and
    # the prediction holds 10 MPa; the secants alone carried the ramp on at 7.5 MPa/s
    ramp = 10.0 + 20.0 * (np.arange(20) - 19) * 0.01
    for k in range(2, 12):              # and on, until the window is all the hold
        past = np.concatenate([ramp, [10.0] * k])[-20:]
        assert np.allclose(predict_reference(past, 0.01, TAU), 10.0), k
    # and where it starts: flat, then the ramp's first two samples
    start = np.concatenate([np.zeros(18), [0.2, 0.4]])
    assert np.allclose(predict_reference(start, 0.01, TAU), 0.4 + 20.0 * TAU)
    # a pedal's quantised reference is not a straight line: no corner is read into it
    pedal = np.array([3.705, 3.776] * 8 + [3.776] * 4)
    assert np.all(np.abs(predict_reference(pedal, 0.01, TAU) - 3.74) < 0.15)


def test_a_pedal_reference_gets_no_curvature() -> None:
    # the pedal chain's reference on `wide` design variant 0's slow release at 3.18 s: a
    # dip of one 0.04 MPa quantisation step over five samples. A parabola fits it
    # within fit_tol_mpa and curves up (5.3 MPa 0.1 s ahead), which started the motor
    # in a release; read as a pedal's (smooth=False) the prediction stays within the
    # quantisation step
    past = np.array([4.5615] * 13 + [4.52] * 5 + [4.5594, 4.5615])
    assert predict_reference(past, 0.01, TAU)[-1] > 5.0
    p = predict_reference(past, 0.01, TAU, smooth=False)
    assert np.all(np.abs(p - 4.55) < 0.05), p[-1]
    # a signal's ramp is still continued exactly
    ramp = 1.0 + 10.0 * (np.arange(20) - 19) * 0.01
    assert np.allclose(predict_reference(ramp, 0.01, TAU, smooth=False), 1.0 + 10.0 * TAU)


def test_the_band_above_the_reference_is_narrower() -> None:
    # a held pressure 3.5 % above a held reference: inside eq 40's 5 % band below
    # and above it (band_above 0.05) both actuators stay off; with the band 2 % above
    # (the default) it is outside, and the valve takes the pressure down
    p = PlantParams()
    model, work = Plant(p), Plant(p)
    model.advance(0.8, 0.0, 300)
    model.advance(0.0, 0.0, 300)
    trace = PlantTrace(200)
    cm = np.array([0.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    cv = np.array([0.0, 0.0, 0.0, 0.1, 0.3, 0.6])
    fut = np.full(160, model.pressure_mpa / 1.035)
    chosen = {}
    for above in (0.05, 0.02):
        for fn in (_choose, _choose_fn):
            P, X, bq0, bx0, _ = kernel_arrays(model, trace)
            _, Xw, bq, bx, out = kernel_arrays(work, trace)
            chosen[(above, fn)] = int(fn(P, X, bq0, bx0, Xw, bq, bx, out, cm, cv, fut, 60, 10,
                                         0.0, 0.0, 0.0, 0.002, 0.002, 0.001, 0.05, above,
                                         0.05, 0.05, -0.05))
    assert chosen[(0.05, _choose)] == chosen[(0.05, _choose_fn)] == 0
    assert chosen[(0.02, _choose)] == chosen[(0.02, _choose_fn)]
    assert cv[chosen[(0.02, _choose)]] > 0.0


def test_a_first_reading_of_noise_does_not_start_the_model_under_pressure() -> None:
    # at rest the sensor's noise reads a few hundredths of an MPa: the model stays at 0
    # (an earlier version started it at that reading and kept a phantom pressure), and a
    # missing reading (NaN) leaves the disturbance as it was
    ctrl = PhysicalMPC(PlantParams())
    ctrl.step(0.0, 0.0, 0.0427)
    assert ctrl._model.pressure_mpa < 0.01
    d = ctrl.disturbance_mpa
    ctrl.step(0.01, 0.0, float("nan"))
    assert ctrl.disturbance_mpa == d
    ctrl.reset()
    ctrl.step(0.0, 6.0, 6.0)                    # a run that starts under pressure
    assert abs(ctrl._model.pressure_mpa - 6.0) < 0.1


def test_is_a_controller_and_resets_to_the_same_run() -> None:
    ctrl = PhysicalMPC(PlantParams())
    assert isinstance(ctrl, Controller) and ctrl.dt_s == 0.01
    m = make_maneuver("step", target_mpa=5.0)
    a = simulate(m, ctrl, PlantParams(), seed=1)
    b = simulate(m, ctrl, PlantParams(), seed=1)
    assert np.array_equal(a.motor_pwm, b.motor_pwm) and np.array_equal(a.pressure, b.pressure)
    assert isinstance(make_controller("pmpc", PlantParams()), PhysicalMPC)


def test_on_its_own_model_steps_settle_without_overshoot() -> None:
    # the controller's model is the plant (the calibrated car, known parameters): the
    # 5 and 10 MPa steps rise to the reference without passing it by more than 0.2 %
    # (the coast check: stopped where the exact model's coast reaches the reference;
    # with the horizon alone 1.9 and 0.5 %) and hold it inside eq 40's band, with
    # one motor start; the paper's GPC-DZ overshoots the same steps (docs/model.md §14)
    p = PlantParams()
    for target in (5.0, 10.0):
        m = make_maneuver("step", target_mpa=target)
        r = simulate(m, PhysicalMPC(p), p, seed=2)
        met = compute_metrics(r, m)
        assert met.overshoot_pct <= 0.2, (target, met.overshoot_pct)
        tail = r.pressure[r.t > 1.0]
        assert np.all(np.abs(tail - target) < max(0.05 * target, 0.05) + 0.05)
        assert met.motor_starts == 1


def test_tracks_the_sine_closer_than_the_gpc_without_preview() -> None:
    # the built-in sine (0.5 Hz, +-3 MPa): the GPC-DZ predicting the reference from its
    # rate trails it (0.18 MPa RMS, docs/model.md §25); on its own model this controller
    # has less than half its error, with no more motor starts than pid-dz
    p = PlantParams()
    m = make_maneuver("sine")

    def rms(r) -> float:
        k = r.t >= 1.0
        return float(np.sqrt(np.mean((r.pressure[k] - r.pressure_ref[k]) ** 2)))

    r = simulate(m, PhysicalMPC(p), p, seed=0)
    gpc = simulate(m, make_controller("gpc-dz", p, prediction=PredictionSettings()), p, seed=0)
    assert rms(r) < 0.5 * rms(gpc)
    pid = simulate(m, make_controller("pid-dz", p), p, seed=0)
    assert compute_metrics(r, m).motor_starts <= compute_metrics(pid, m).motor_starts


def test_the_observer_removes_a_model_error() -> None:
    # the model's supply voltage 10 % low (its pump too weak): the output disturbance
    # still brings the held pressure onto the reference; without it (the gain's
    # smallest share) the pressure settles where the wrong model puts it
    plant = PlantParams()
    wrong = plant.replace(motor={"supply_voltage_v": 10.8}, wheel={"leak_m3_per_s_pa":
                                                                  plant.wheel.leak_m3_per_s_pa * 5})
    m = make_maneuver("step", target_mpa=8.0)
    def tail_error(gain: float) -> float:
        r = simulate(m, PhysicalMPC(wrong, PmpcSettings(observer_gain=gain)), plant, seed=4)
        return float(np.mean(r.pressure[r.t > 1.2]) - 8.0)
    assert abs(tail_error(0.1)) < 0.2
    assert abs(tail_error(1e-4)) > abs(tail_error(0.1))


def test_bad_settings_name_the_setting() -> None:
    for kw, word in (({"horizon_s": 0.0}, "horizon_s"), ({"motor_levels": ()}, "motor_levels"),
                     ({"valve_levels": (1.5,)}, "valve_levels"),
                     ({"observer_gain": 0.0}, "observer_gain"), ({"window": 2}, "window"),
                     ({"start_cost": -1.0}, "start_cost"), ({"band": 0.9}, "band"),
                     ({"fit_tol_mpa": float("nan")}, "fit_tol_mpa"),
                     ({"rate_window": 1}, "rate_window"), ({"latch_mpa": 2.0}, "latch_mpa"),
                     ({"window": 30}, "must not exceed rate_window"),
                     ({"tail_s": -0.1}, "tail_s"), ({"coast_margin_mpa": 2.0}, "coast_margin"),
                     ({"band_above": 0.9}, "band_above")):
        with pytest.raises(ValueError, match=word):
            PmpcSettings(**kw)
    with pytest.raises(ValueError, match="whole number of plant ticks"):
        PhysicalMPC(PlantParams(), PmpcSettings(dt_s=0.0105))
