"""The GPC on the nonlinear plant: the paper's claims, noise, self-tuning safeguards."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from ehb.cli import main
from ehb.control import PwmCommand
from ehb.control.gpc import GPC
from ehb.control.selftuning import SelfTuningGPC
from ehb.experiments.gpc_figures import FIGURES
from ehb.params import PlantParams
from ehb.sim import compute_metrics, make_maneuver, simulate, time_optimal_t90
from ehb.sim.controllers import MOTOR_DT_S, MOTOR_GPC, gpc, identified_models, make_controller

#: the tracking profile's length in the figures' quick mode (``fig22(quick=True)``)
QUICK_TRACK_S = 5.0


def _figure_values(figure: str, params: PlantParams, tmp_path) -> dict:
    """Run one controller figure in quick mode; its PNGs exist; its measured numbers."""
    exp = FIGURES[figure](params, tmp_path, quick=True)
    assert exp.files
    for name in exp.files:
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    return exp.values


def test_fig18_larger_np_less_overshoot_slower_rise(tmp_path, params: PlantParams) -> None:
    # the paper's Figure 18 (8 MPa step, Nu = 1): Np = 1 overshoots about 2 MPa;
    # larger Np, less overshoot; Np = 20 and 30 negligible overshoot but a slower
    # rise; up to Np about 10 the same fast rise
    rows = _figure_values("18", params, tmp_path)["by_np"]
    os_ = {int(n): r["overshoot_mpa"] for n, r in rows.items()}
    t90 = {int(n): r["t90_s"] for n, r in rows.items()}
    assert sorted(os_) == [1, 5, 10, 20, 30]
    assert 1.0 <= os_[1] <= 3.0                       # "about 2 MPa" (we measure 1.4)
    by_np = [os_[n] for n in sorted(os_)]
    assert by_np == sorted(by_np, reverse=True)       # never more overshoot at a larger Np
    assert os_[20] < 0.01 * 8.0 and os_[30] < 0.01 * 8.0   # negligible: < 1 % of the step
    assert min(t90[20], t90[30]) > t90[10]
    fast = [t90[1], t90[5], t90[10]]
    assert max(fast) <= 1.1 * min(fast)


def test_fig20_larger_nu_more_flexible_less_stable(tmp_path, params: PlantParams) -> None:
    # the paper's Figure 20 (the same step, Np = 8): larger Nu is more flexible
    # (rises no later) but less stable (overshoots more than Nu = 1)
    rows = _figure_values("20", params, tmp_path)["by_nu"]
    os_ = {int(n): r["overshoot_mpa"] for n, r in rows.items()}
    t90 = {int(n): r["t90_s"] for n, r in rows.items()}
    assert sorted(os_) == [1, 2, 3, 4]
    assert all(os_[nu] > os_[1] for nu in (2, 3, 4))
    assert all(t90[nu] <= t90[1] for nu in (2, 3, 4))


def test_fig21_np_near_the_delay_releases_fastest(tmp_path, params: PlantParams) -> None:
    # the paper's Figure 21 (8 -> 2 MPa, motor stopped, Nu = 1): Np close to the
    # delay is the fastest; larger Np is slower, with more on-off operation. The
    # valve model identified on our plant has d = 1 sample of 20 ms
    rows = _figure_values("21", params, tmp_path)["by_np"]
    t = {int(n): r["t90_fall_s"] for n, r in rows.items()}
    sw = {int(n): r["valve_switches"] for n, r in rows.items()}
    assert sorted(t) == [1, 2, 3, 5, 10] and None not in t.values()
    fastest = min(n for n in t if t[n] == min(t.values()))
    assert fastest <= 2
    assert t[10] > t[fastest]
    assert sw[10] > sw[fastest]


def test_fig22_dead_zone_gpc_against_pid(tmp_path, params: PlantParams) -> None:
    # the paper's Figures 22-23 (tracking profile): the GPC with dead zone has
    # fewer start-stops and less overshoot than the PID with and without it;
    # without the dead zone the GPC runs the motor constantly
    values = _figure_values("22", params, tmp_path)
    rows = values["by_controller"]
    starts = {n: r["motor_starts"] + r["valve_switches"] for n, r in rows.items()}
    assert starts["gpc-dz"] < min(starts["pid"], starts["pid-dz"])
    assert rows["gpc-dz"]["overshoot_mpa"] < min(rows["pid"]["overshoot_mpa"],
                                                 rows["pid-dz"]["overshoot_mpa"])
    assert rows["gpc"]["motor_on_time_s"] > 0.5 * QUICK_TRACK_S
    assert rows["gpc"]["motor_on_time_s"] > 2.0 * rows["gpc-dz"]["motor_on_time_s"]
    # our own target, not the paper's: the default GPC on the 8 MPa step within
    # 15 % of the time-optimal t90 (full motor PWM from rest), overshoot < 2 %
    step = values["step_gpc_dz"]
    assert step["t90_s"] <= 1.15 * values["t90_optimal_s"]
    assert step["overshoot_pct"] < 2.0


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

    def step(self, t_s: float, ref: float, y: float, pedal=None) -> PwmCommand:
        if t_s >= self.t_stuck:
            self._frozen = y if self._frozen is None else self._frozen
            y = self._frozen
        return self.inner.step(t_s, ref, y, pedal)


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


def test_cli_gpc_json_t90_and_overrides(capsys, monkeypatch) -> None:
    assert main(["simulate", "--maneuver", "step", "--controller", "gpc-dz", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["t90_s"] is not None and out["t90_optimal_s"] is not None
    assert out["t90_s"] <= 1.15 * out["t90_optimal_s"]
    # --np/--nu/--gamma reach the motor channel: the same controller and maneuver
    # with and without them, and every motor GPC built is recorded
    built: list[GPC] = []
    real_init = GPC.__init__

    def recording_init(self, *args, **kwargs) -> None:
        real_init(self, *args, **kwargs)
        built.append(self)

    monkeypatch.setattr(GPC, "__init__", recording_init)
    runs, motor = {}, {}
    for flags in ((), ("--np", "8", "--nu", "2"), ("--np", "8", "--nu", "2", "--gamma", "0.5")):
        built.clear()
        assert main(["simulate", "--maneuver", "step", "--controller", "gpc", "--json",
                     *flags]) == 0
        runs[flags] = json.loads(capsys.readouterr().out)
        [motor[flags]] = [g for g in built if g.dt_s == MOTOR_DT_S]
    default, paper, paper_g = (motor[f] for f in runs)
    assert default.settings == MOTOR_GPC
    # the paper's choice (Figure 20): Np = 8, Nu = 2, everything else the default's
    assert paper.settings == replace(MOTOR_GPC, Np=8, Nu=2)
    assert paper.pred.F1.shape == (8, 2)                 # the predictor really has them
    assert paper_g.settings == replace(MOTOR_GPC, Np=8, Nu=2, gamma=0.5)
    (d_run, p_run, g_run) = runs.values()
    assert p_run["overshoot_mpa"] != d_run["overshoot_mpa"]
    assert g_run["overshoot_mpa"] != p_run["overshoot_mpa"]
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
