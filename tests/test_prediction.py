"""Reference prediction without preview (``ehb.control.prediction``, docs/model.md §25).

References: the rate estimator against ramps and steps whose rate is known by
construction; the GPC's predicted ramp against the GPC's own preview path fed
the same ramp as a known future reference (an independent code path: the
preview function and the box QP instead of the precomputed rate term); the
closed loop against the shipped ``gpc-dz`` (a step's numbers unchanged, to the
bit: a step has no rate).
"""

from __future__ import annotations

import numpy as np
import pytest

from ehb.control.gpc import GPC, GPCSettings
from ehb.control.prediction import PredictionSettings, ReferenceRate
from ehb.ident import PAPER_EQ17
from ehb.params import PlantParams
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import MOTOR_GPC, gpc_from_models, identified_models


def test_rate_of_a_ramp_is_exact_after_half_the_window() -> None:
    rr = ReferenceRate(PredictionSettings(window=5), 0.01)
    rates = [rr.update(2.0 + 7.5 * 0.01 * k) for k in range(12)]
    assert rates[0] == 0.0 and rates[1] == 0.0           # fewer than two differences
    np.testing.assert_allclose(rates[2:], 7.5, rtol=1e-9)


def test_a_step_has_no_rate_and_two_jumps_are_ignored() -> None:
    rr = ReferenceRate(PredictionSettings(window=5), 0.01)
    ref = [0.0] * 5 + [8.0] * 10
    assert all(rr.update(r) == 0.0 for r in ref)
    rr.reset()
    ref = [0.0] * 5 + [4.0, 8.0] + [8.0] * 10             # a step taken in two samples
    assert all(rr.update(r) == 0.0 for r in ref)


def test_the_rate_is_clipped_and_the_lead_never_below_zero() -> None:
    s = PredictionSettings(window=3, lead_s=0.1, max_rate_mpa_s=20.0)
    rr = ReferenceRate(s, 0.01)
    for k in range(6):
        rate = rr.update(1.0 * k)                        # 100 MPa/s
    assert rate == 20.0
    assert rr.lead(5.0) == pytest.approx(7.0)
    rr.reset()
    for k in range(6):
        rr.update(max(1.0 - 0.2 * k, 0.0))               # falling at 20 MPa/s to 0
    assert rr.rate < 0 and rr.lead(0.0) == 0.0


@pytest.mark.parametrize("bad", [dict(window=4), dict(window=0), dict(lead_s=-0.1),
                                 dict(max_rate_mpa_s=0.0), dict(horizon_s=-1.0)])
def test_bad_settings_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        PredictionSettings(**bad)


@pytest.mark.parametrize("nu", [1, 2])
def test_the_predicted_ramp_is_the_preview_of_that_ramp(nu: int) -> None:
    """GPC with ``reference_rate`` (the fast path's precomputed rate term) == GPC with
    ``preview`` of the same ramp, ``r + rate * min(tau, horizon)`` (the preview path)."""
    rate, horizon, t0, r0 = 12.0, 0.15, 0.0, 3.0
    s = GPCSettings(Np=13, Nu=nu, gamma=0.5, observer_pole=0.8)
    a = GPC(PAPER_EQ17, s)
    a.set_rate_horizon(horizon)
    state = {"t": t0, "r": r0}

    def ramp(t: np.ndarray) -> np.ndarray:
        return state["r"] + rate * np.minimum(np.asarray(t) - state["t"], horizon)

    from dataclasses import replace

    b = GPC(PAPER_EQ17, replace(s, preview=True), preview=ramp)
    y = 0.0
    for k in range(40):
        t = k * 0.01
        state["t"], state["r"] = t, r0 + 0.1 * k
        a.reference_rate = rate
        ua = a.step(t, state["r"], y)
        ub = b.step(t, state["r"], y)
        assert ua == pytest.approx(ub, abs=1e-12), k
        y = 0.9 * y + 0.5 * ua                           # any plant: the two see the same
    assert 0.0 < ua <= 1.0


def test_a_zero_horizon_is_no_prediction() -> None:
    a, b = GPC(PAPER_EQ17, MOTOR_GPC), GPC(PAPER_EQ17, MOTOR_GPC)
    a.set_rate_horizon(0.0)
    a.reference_rate = 30.0
    assert a.step(0.0, 5.0, 1.0) == b.step(0.0, 5.0, 1.0)


@pytest.fixture(scope="module")
def models():
    return identified_models(PlantParams())


def test_a_step_is_run_exactly_as_without_prediction(models) -> None:
    step = make_maneuver("step")
    a = simulate(step, gpc_from_models(models, dead_zone=True), PlantParams())
    b = simulate(step, gpc_from_models(models, dead_zone=True,
                                       prediction=PredictionSettings()), PlantParams())
    assert np.array_equal(a.pressure, b.pressure)
    assert np.array_equal(a.motor_pwm, b.motor_pwm)


def test_prediction_removes_most_of_the_lag_on_the_sine(models) -> None:
    """Built-in sine (0.5 Hz, +-3 MPa): the shipped gpc-dz trails it (RMS error 0.73 MPa
    after 1 s, issue 13's baseline); predicting the reference from its rate cuts that to
    below a third without more motor starts (ehb reproduce's Figs 18-27 are not run with
    prediction: the paper's controller holds the reference)."""
    sine = make_maneuver("sine")

    def rms(r) -> float:
        k = r.t >= 1.0
        return float(np.sqrt(np.mean((r.pressure[k] - r.pressure_ref[k]) ** 2)))

    base = simulate(sine, gpc_from_models(models, dead_zone=True), PlantParams())
    pred = simulate(sine, gpc_from_models(models, dead_zone=True,
                                          prediction=PredictionSettings()), PlantParams())
    assert rms(base) > 0.6
    assert rms(pred) < rms(base) / 3
    mb, mp = compute_metrics(base, sine), compute_metrics(pred, sine)
    assert mp.motor_starts <= mb.motor_starts


def test_with_prediction_the_valve_stays_open_through_a_fall(models) -> None:
    """The lead opens the valve before the reference has stopped falling; the pressure
    then enters eq 40's band while the reference still falls. Latched (as the motor is),
    the valve stays open until the pressure meets the reference: on the built-in ``ramp``
    (up, hold, down at 10 MPa/s) 4 openings, against 30 when the band closes it (the
    same pair with the latch taken off; docs/model.md §25)."""
    from dataclasses import replace

    ramp = make_maneuver("ramp")
    pred = gpc_from_models(models, dead_zone=True, prediction=PredictionSettings())
    assert pred.supervisor.latch_valve and pred.supervisor.latch_motor
    assert not gpc_from_models(models, dead_zone=True).supervisor.latch_valve
    assert not gpc_from_models(models, prediction=PredictionSettings()).supervisor.latch_valve
    unlatched = gpc_from_models(models, dead_zone=True, prediction=PredictionSettings())
    unlatched.supervisor = replace(unlatched.supervisor, latch_valve=False)
    got = {name: compute_metrics(simulate(ramp, c, PlantParams()), ramp)
           for name, c in (("latched", pred), ("unlatched", unlatched))}
    assert got["latched"].valve_switches <= 5 < 20 <= got["unlatched"].valve_switches
    assert got["latched"].rms_error_mpa <= got["unlatched"].rms_error_mpa
