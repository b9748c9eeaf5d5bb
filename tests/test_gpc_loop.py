"""The GPC on the nonlinear plant: the paper's claims, noise, self-tuning safeguards."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from ehb.cli import main
from ehb.control import PwmCommand
from ehb.control.selftuning import SelfTuningGPC
from ehb.experiments.gpc_figures import FIGURES, time_optimal_t90
from ehb.params import PlantParams
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import MOTOR_GPC, gpc, identified_models, make_controller


@pytest.mark.parametrize("figure", sorted(FIGURES))
def test_paper_claims_hold_on_our_plant(figure: str, tmp_path, params: PlantParams) -> None:
    # Figures 18-23 (NOTES.md §9-10): each claim as judged from the run (quick mode)
    exp = FIGURES[figure](params, tmp_path, quick=True)
    for name in exp.files:
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    failed = [(c.name, c.measured) for c in exp.claims if not c.passed]
    assert not failed


def test_time_optimal_reference_by_hand(params: PlantParams) -> None:
    # the full-PWM run passes 7.2 MPa about when the identified model says
    # (eq 17 from rest at u = 1: 8 MPa at 0.26 s, so 7.2 MPa a little earlier)
    assert 0.18 < time_optimal_t90(params, 8.0) < 0.26


def _motor_pwm_variation(controller_name: str, params: PlantParams, **kw) -> float:
    m = make_maneuver("ramp")
    ctl = gpc(params, dead_zone=True, **kw) if kw else make_controller(controller_name, params)
    r = simulate(m, ctl, params)
    rising = (r.t > 0.6) & (r.t < 4.5)
    return float(np.sum(np.abs(np.diff(r.motor_pwm[rising]))) / 3.9)


def test_observer_polynomial_stops_motor_chatter(params: PlantParams) -> None:
    # with the default sensor noise (20 kPa, 6 kPa steps) the GPC without T moves
    # the motor PWM by many units per second while tracking the ramp; the T
    # observer (1 - 0.8 z^-1)^2 cuts that to a few
    raw = _motor_pwm_variation("gpc-dz", params, motor=replace(MOTOR_GPC, observer_pole=0.0))
    with_t = _motor_pwm_variation("gpc-dz", params)
    assert with_t < 0.5 * raw
    assert with_t < 6.0


class StuckSensor:
    """Wraps a controller; after ``t_stuck`` the pressure reading freezes."""

    def __init__(self, inner, t_stuck: float) -> None:
        self.inner, self.t_stuck = inner, t_stuck
        self.name, self.dt_s = inner.name, inner.dt_s
        self._frozen = None

    def reset(self) -> None:
        self.inner.reset()
        self._frozen = None

    def step(self, t_s: float, ref: float, y: float) -> PwmCommand:
        if t_s >= self.t_stuck:
            self._frozen = y if self._frozen is None else self._frozen
            y = self._frozen
        return self.inner.step(t_s, ref, y)


def test_self_tuning_survives_a_stuck_sensor(params: PlantParams) -> None:
    ctl = make_controller("stgpc-dz", params)
    st = ctl.motor
    assert isinstance(st, SelfTuningGPC)
    m = make_maneuver("staircase")
    r = simulate(m, StuckSensor(ctl, 3.0), params)
    assert np.all((r.motor_pwm >= 0) & (r.motor_pwm <= 1))
    poles = st.model.poles()
    assert np.all(np.abs(poles) < 1.0) and np.all(np.isfinite(st.model.theta))
    ratio = st.model.static_gain() / st.stored.static_gain()
    assert 0.5 <= ratio <= 2.0
    # the frozen readings were skipped or their updates rejected, never absorbed
    assert st.skipped + st.rejected > 0


def test_self_tuning_on_a_softer_fluid_stays_bounded(params: PlantParams) -> None:
    # bulk modulus 30 % lower than the plant the models were identified on. In
    # closed loop the fast (motor) pole moves toward the model identified on the
    # new plant; the slow pole is poorly excited by short motor bursts, so the
    # parameter bands must hold it (measured: it does not converge, see README)
    soft = params.replace(wheel={"bulk_modulus_pa": 0.7 * params.wheel.bulk_modulus_pa})
    stored = identified_models(params).motor_model
    truth = identified_models(soft).motor_model
    ctl = make_controller("stgpc-dz", params)
    st = ctl.motor
    assert isinstance(st, SelfTuningGPC)
    for name in ("staircase", "track", "slow-apply") * 2:
        r = simulate(make_maneuver(name), ctl, soft)
        assert np.all(np.isfinite(r.pressure)) and np.all(r.motor_pwm <= 1.0)
    assert st.accepted > 50
    fast = np.sort(st.model.poles().real)[0]
    fast0, fast_true = np.sort(stored.poles().real)[0], np.sort(truth.poles().real)[0]
    assert abs(fast - fast_true) < 0.5 * abs(fast0 - fast_true)
    dev = np.abs(np.sort(st.model.poles().real) - np.sort(stored.poles().real))
    assert np.all(dev <= st.tuning.pole_band + 1e-12)
    lo, hi = st.tuning.gain_band
    assert lo <= st.model.static_gain() / stored.static_gain() <= hi


def test_gpc_dz_slow_release_never_starts_the_motor(params: PlantParams) -> None:
    # Figure 27: during the release the motor controller output stays zero
    m = make_maneuver("slow-release")
    met = compute_metrics(simulate(m, make_controller("gpc-dz", params), params), m)
    assert met.motor_starts <= 1
    assert met.motor_on_time_s < 0.05


def test_cli_gpc_json_t90_and_overrides(capsys) -> None:
    assert main(["simulate", "--maneuver", "step", "--controller", "gpc-dz", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["t90_s"] is not None and out["t90_optimal_s"] is not None
    assert out["t90_s"] <= 1.15 * out["t90_optimal_s"]
    assert main(["simulate", "--maneuver", "step", "--controller", "gpc", "--np", "8",
                 "--nu", "2", "--gamma", "0.5", "--json"]) == 0
    paper = json.loads(capsys.readouterr().out)
    assert paper["overshoot_mpa"] != out["overshoot_mpa"]
    assert main(["simulate", "--maneuver", "track", "--controller", "stgpc-dz", "--json",
                 "--duration", "3"]) == 0
    track = json.loads(capsys.readouterr().out)
    assert "t90_optimal_s" not in track


@pytest.mark.parametrize("argv, words", [
    (["--controller", "gpc", "--np", "2", "--nu", "3"], ["Nu (3) must not exceed Np (2)"]),
    (["--controller", "pid", "--np", "5"], ["apply to the GPC"]),
    (["--controller", "gpc", "--gamma", "-1"], ["--gamma"]),
])
def test_cli_gpc_bad_settings_exit_2(argv, words, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["simulate", "--maneuver", "step", *argv]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_reference_preview_cuts_the_ramp_lag(capsys) -> None:
    # a known future reference (an ACC or ESC request) lets the GPC lead the ramp
    rms = {}
    for flags in ([], ["--preview"]):
        assert main(["simulate", "--maneuver", "ramp", "--controller", "gpc", "--json",
                     *flags]) == 0
        rms[bool(flags)] = json.loads(capsys.readouterr().out)["rms_error_mpa"]
    assert rms[True] < 0.5 * rms[False]
