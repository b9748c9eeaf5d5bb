"""The GPC's tracking mode (``GPCSettings.track_ramp_steps``, docs/model.md §25).

While the reference's rate exceeds ``track_rate_mpa_s``, the channel plans two
input levels ``u(k)`` and ``u(k + n)`` on a straight line (``n = 1``: Nu = 2);
a holding reference keeps the designed law. References: the classic Nu = 2 GPC
(Clarke, Mohtadi and Tuffs 1987) for ``n = 1``; the same QP solved by
``scipy.optimize.minimize`` (L-BFGS-B on the box) for ``n > 1``; the readable
loop for the compiled twin, bit for bit.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

from ehb.control.compiled import pack_controller
from ehb.control.gpc import GPC, GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.control.supervisor import HOLD, MOTOR
from ehb.ident import PAPER_EQ17
from ehb.params import PlantParams
from ehb.plant import Plant
from ehb.sim import make_maneuver, simulate
from ehb.sim.compiled import run_compiled
from ehb.sim.controllers import MOTOR_GPC, gpc_from_models, identified_models

TRACK = replace(MOTOR_GPC, track_ramp_steps=10)


def _warm(g: GPC, rate: float, steps: int = 30) -> float:
    """Drive ``g`` on a ramp reference with a first-order plant; return the last y."""
    y = 0.0
    for k in range(steps):
        g.reference_rate = rate
        u = g.step(0.01 * k, 1.0 + 0.1 * k, y)
        y = 0.95 * y + 0.6 * u
    return y


def test_one_ramp_step_is_the_classic_nu_2() -> None:
    """n = 1: the two levels are u(k) and u(k+1), held after: Nu = 2's rows exactly."""
    a = GPC(PAPER_EQ17, replace(MOTOR_GPC, Nu=1, track_ramp_steps=1))
    b = GPC(PAPER_EQ17, replace(MOTOR_GPC, Nu=2))
    tr = a._track
    assert tr is not None
    for mine, ref in ((tr.PG, b._PG), (tr.PF2, b._PF2), (tr.pw, b._pw), (tr.pu, b._pu),
                      (tr.hv, b._hv), (tr.pt, b._pt)):
        np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12)


def test_the_tracking_step_solves_its_qp() -> None:
    """u(k) is the minimiser over (u(k), u(k+n)) in [0, 1]^2 of
    ``|F1 DU + free - W|^2 + gamma |DU|^2`` with DU the straight line's increments,
    solved independently by scipy (L-BFGS-B) from ``predictor``'s F1 over n + 1 moves."""
    from ehb.control.carima import predictor

    n, rate = 10, 8.0
    g = GPC(PAPER_EQ17, TRACK)
    g.set_rate_horizon(0.15)
    y = _warm(g, rate)
    r = 4.5
    probe = copy.deepcopy(g)
    probe.reference_rate = rate
    probe._observe(y)
    free, up = probe.free_response(), probe.u_prev
    W = probe._reference(r)
    s = g.settings
    F1 = predictor(g.model, s.Np, n + 1, g.model.delay_samples + 1, s.T()).F1

    def cost(v: np.ndarray) -> float:
        du = np.zeros(n + 1)
        du[0] = v[0] - up
        du[1:] = (v[1] - v[0]) / n
        e = F1 @ du + free - W
        return float(e @ e + s.gamma * du @ du)

    best = min((minimize(cost, x0, method="L-BFGS-B", bounds=[(0.0, 1.0)] * 2,
                         options={"ftol": 1e-15, "gtol": 1e-12})
                for x0 in ([0.5, 0.5], [0.0, 1.0], [1.0, 0.0])), key=lambda res: res.fun)
    designed = copy.deepcopy(g)
    designed._track = None                          # the same state, the designed rows
    g.reference_rate = designed.reference_rate = rate
    u = g.step(0.3, r, y)
    assert u == pytest.approx(best.x[0], abs=1e-5)
    assert abs(u - designed.step(0.3, r, y)) > 1e-3  # the two laws differ here


def test_a_holding_reference_keeps_the_designed_law() -> None:
    """Below the rate threshold the tracking channel is the designed one, bit for bit;
    above it, it is not."""
    a, b = GPC(PAPER_EQ17, TRACK), GPC(PAPER_EQ17, MOTOR_GPC)
    for g in (a, b):
        g.set_rate_horizon(0.15)
    assert _warm(a, 0.9) == _warm(b, 0.9)                # |rate| <= 1 MPa/s
    a, b = GPC(PAPER_EQ17, TRACK), GPC(PAPER_EQ17, MOTOR_GPC)
    for g in (a, b):
        g.set_rate_horizon(0.15)
    assert _warm(a, 8.0) != _warm(b, 8.0)


@pytest.mark.parametrize("bad", [
    {"track_ramp_steps": 13},                      # not below Np = 13
    {"track_ramp_steps": -1},
    {"track_ramp_steps": 2.5},
    {"track_ramp_steps": 10.0},                    # a float, not a step count
    {"track_ramp_steps": True},
    {"track_ramp_steps": 5, "Nu": 3},
    {"track_ramp_steps": 5, "preview": True},
    {"track_rate_mpa_s": 0.0},
    {"track_rate_mpa_s": float("nan")},
])
def test_bad_tracking_settings_are_refused(bad: dict) -> None:
    with pytest.raises(ValueError, match="track"):
        replace(MOTOR_GPC, **bad)


@pytest.fixture(scope="module")
def models():
    return identified_models(PlantParams())


@pytest.mark.parametrize("nu", [1, 2])
def test_the_compiled_twin_tracks_bit_for_bit(models, nu: int) -> None:
    """The compiled loop runs the tracking mode (its rows after the designed ``Nu``
    ones), its hysteresis and the motor's ride-through as ``simulate`` does, to the bit,
    on the built-in sine."""
    sine = make_maneuver("sine")
    c = gpc_from_models(models, dead_zone=True, motor=replace(TRACK, Nu=nu),
                        prediction=PredictionSettings())
    a = simulate(sine, c, PlantParams(), seed=3)
    b = run_compiled(sine, pack_controller(c), Plant(PlantParams()), 3, c.name)
    for f in ("pressure", "motor_pwm", "valve_pwm"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    plain = gpc_from_models(models, dead_zone=True, motor=replace(MOTOR_GPC, Nu=nu),
                            prediction=PredictionSettings())
    assert not np.array_equal(a.motor_pwm, simulate(sine, plain, PlantParams(), seed=3).motor_pwm)
    assert c.name == "gpc-dz+pred+track" and plain.name == "gpc-dz+pred"


def test_a_rising_reference_keeps_the_motor_on_through_the_hold(models) -> None:
    """With prediction and the tracking mode, a running motor is not stopped by eq 40's
    hold while the reference rises faster than the threshold; without the tracking mode
    (or without prediction) the hold stops it."""
    def modes(motor: GPCSettings, prediction: PredictionSettings | None) -> list[int]:
        c = gpc_from_models(models, dead_zone=True, motor=motor, prediction=prediction)
        out = []
        for k in range(40):
            r = 2.0 + 0.1 * k                          # 10 MPa/s
            # low (the motor starts), then just above the led reference r + 10 * 0.06:
            # inside eq 40's band, where the hold stops a motor
            y = 1.0 if k < 10 else r + 0.65
            c.step(0.01 * k, r, y)
            out.append(c.mode)
        return out

    with_track = modes(TRACK, PredictionSettings())
    assert with_track[5] == MOTOR and all(m == MOTOR for m in with_track[10:])
    without = modes(MOTOR_GPC, PredictionSettings())
    assert without[5] == MOTOR and HOLD in without[10:]
    with pytest.raises(ValueError, match="give it a prediction"):
        gpc_from_models(models, dead_zone=True, motor=TRACK)  # no rate: nothing to track


def test_the_mode_starts_above_the_threshold_and_ends_below_half_of_it() -> None:
    """In at |rate| > 1 MPa/s, out at < TRACK_LEAVE (0.5) of it: a rate hovering near
    the threshold does not flick the law; a falling reference counts by its size."""
    from ehb.control.gpc import TRACK_LEAVE

    assert TRACK_LEAVE == 0.5
    g = GPC(PAPER_EQ17, TRACK)
    seen = []
    for k, rate in enumerate((0.9, 1.2, 0.8, 0.6, 0.4, 0.8, 1.0, 1.1, -1.5, -0.4)):
        g.reference_rate = rate
        g.step(0.01 * k, 3.0, 1.0)
        seen.append(g.tracking)
    assert seen == [False, True, True, True, False, False, False, True, True, False]


def test_the_command_line_tracks_with_predict_only(capsys) -> None:
    """``ehb simulate --predict --track 10`` runs the tracking mode (the built-in sine's
    RMS error below ``--predict`` alone); ``--track`` without ``--predict`` is refused
    with the reason, an out-of-range N with the range."""
    import json

    from ehb.cli import main

    base = ["simulate", "--controller", "gpc-dz", "--maneuver", "sine", "--json"]
    assert main([*base, "--predict"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*base, "--predict", "--track", "10"]) == 0
    tracked = json.loads(capsys.readouterr().out)
    assert tracked["rms_error_mpa"] < plain["rms_error_mpa"]
    for extra, match in ((["--track", "10"], "--track needs --predict"),
                         (["--predict", "--track", "13"], "must be a whole number in 0..Np-1")):
        assert main([*base, *extra]) == 2
        assert match in capsys.readouterr().err
