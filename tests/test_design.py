"""``ehb design``: the identified models as a plant, the search, controller files.

References: the ARX recursion of the pressurising stage against
``scipy.signal.lfilter`` (an independent implementation of the same
difference equation); the depressurising stage against the exact solution of
eq 18's integrator, ``ln y(n) = ln y0 + n b u``; the perturbed models against
their definition (poles by ``numpy.roots``, static gain ``B(1)/A(1)``); the
compiled loop against the readable plant stepped by ``ehb.sim.simulate``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from ehb.cli import main
from ehb.control.compiled import pack_controller
from ehb.design import (
    UNCERTAINTY,
    DesignFileError,
    ModelPlant,
    Perturbation,
    check_pair,
    design,
    design_of,
    load_design,
    perturb,
    write_design,
)
from ehb.design.search import DESIGN_MANEUVERS, PREDICTION_GRID, run_cost, valve_candidates
from ehb.design.surrogate import SurrogateArrays, full_input_t90, run_surrogate
from ehb.ident.modelfile import sha256_of, write_models
from ehb.params import PlantParams
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC, PlantModels, gpc_from_models


@pytest.fixture(scope="module")
def models(stages) -> PlantModels:
    return PlantModels.from_stages(*stages)


@pytest.fixture(scope="module")
def model_toml(model_file, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("design") / "m.toml"
    write_models(path, model_file)
    return path


# ----------------------------------------------------------------- the surrogate plant

def test_pump_stage_is_the_arx_recursion_while_the_pressure_rises(models) -> None:
    """From rest at a constant PWM the pressure only rises, so the check-valve hold never
    acts and the plant is eq 17's difference equation (scipy's lfilter)."""
    plant = ModelPlant(models, noise_mpa=0.0, resolution_mpa=0.0)
    plant.reset(0.0)
    v = 0.7
    y = np.array([plant.step(v, 0.0).pressure_true_mpa for _ in range(150)])
    m = models.motor_model
    u = np.full(151, float(models.motor_map(v)))
    b = np.concatenate([np.zeros(1 + m.delay_samples), m.b])
    ref = lfilter(b, np.concatenate([[1.0], m.a]), u)     # y(0..150); step k returns y(k+1)
    assert np.all(np.diff(y) >= 0.0)
    np.testing.assert_allclose(y, ref[1:], rtol=1e-12, atol=1e-12)


def test_valve_stage_is_eq18s_integrator_on_ln_y(models) -> None:
    """Valve open at a constant PWM from 8 MPa: every valve sample after the delay ln y
    falls by b u (the exact solution of (1 - z^-1) ln y = b u(k-1-d))."""
    plant = ModelPlant(models, noise_mpa=0.0, resolution_mpa=0.0)
    plant.reset(8.0)
    v = 0.6
    y = np.array([plant.step(0.0, v).pressure_true_mpa for _ in range(40)])
    vm, ve = models.valve_model, plant.valve_every
    bu = float(vm.b.sum() * models.valve_map(v))
    samples = y[ve - 1::ve]                # after each valve sample's step
    n = np.arange(samples.size)            # valve samples taken before this one's end
    expect = 8.0 * np.exp(bu * np.maximum(n - vm.delay_samples, 0))
    np.testing.assert_allclose(samples, expect, rtol=1e-12)


def test_a_stopped_motor_and_a_closed_valve_hold_the_pressure(models) -> None:
    plant = ModelPlant(models, noise_mpa=0.0, resolution_mpa=0.0)
    plant.reset(0.0)
    for _ in range(60):
        plant.step(0.8, 0.0)
    held = [plant.step(0.0, 0.0).pressure_true_mpa for _ in range(100)]
    assert held[0] > 5.0
    assert max(held) - min(held) < 1e-9 + (held[-1] - held[0])    # never falls
    assert held[-1] >= held[0]


def test_the_compiled_loop_is_the_plant_under_simulate(models) -> None:
    """Twin: ModelPlant stepped by ehb.sim.simulate (the readable loop) and the compiled
    loop give the same commands, and pressures to 1e-12 MPa, on the same noise."""
    ctrl = gpc_from_models(models, dead_zone=True)
    cc = pack_controller(ctrl)
    sa = SurrogateArrays.of(models)
    for name in ("step", "staircase", "sine"):
        maneuver = make_maneuver(name)
        r = simulate(maneuver, ctrl, PlantParams(), plant=ModelPlant(models, seed=5))
        n = r.t.size - 1
        w = np.random.default_rng(5).standard_normal(n)
        s = run_surrogate(cc, sa, r.pressure_ref[:n], maneuver.initial_pressure_mpa, w)
        assert np.array_equal(s.motor_pwm, r.motor_pwm[:n]), name
        assert np.array_equal(s.valve_pwm, r.valve_pwm[:n]), name
        np.testing.assert_allclose(s.y, r.pressure[:n], atol=1e-12)


def test_perturbations_are_what_they_say(models) -> None:
    m = models.motor_model
    gain = m.b.sum() / (1 + m.a.sum())
    slow = max(np.roots(np.concatenate([[1.0], m.a])).real)
    tau = -m.ts_s / math.log(slow)
    q = perturb(models, Perturbation("t", slow_tau=1.3)).motor_model
    poles = np.sort(np.roots(np.concatenate([[1.0], q.a])).real)
    assert poles[-1] == pytest.approx(math.exp(-m.ts_s / (1.3 * tau)), rel=1e-9)
    assert q.b.sum() / (1 + q.a.sum()) == pytest.approx(gain, rel=1e-12)
    g = perturb(models, Perturbation("g", gain=0.7, delay=1))
    assert g.motor_model.b.sum() / (1 + g.motor_model.a.sum()) == pytest.approx(0.7 * gain)
    assert g.motor_model.delay_samples == m.delay_samples + 1
    assert g.valve_model.delay_samples == models.valve_model.delay_samples + 1
    s = perturb(models, Perturbation("s", map_shift=0.03))
    assert s.motor_map.dead_zone_end == pytest.approx(models.motor_map.dead_zone_end + 0.03)
    assert float(s.motor_map(1.0)) == 1.0
    assert len({p.name for p in UNCERTAINTY}) == len(UNCERTAINTY)
    with pytest.raises(ValueError, match="gain must be > 0"):
        Perturbation("bad", gain=0.0)


def test_full_input_t90_is_the_fastest_rise(models) -> None:
    """No controller rises faster on the model than its full input (the bound the rise
    is judged against): the shipped gpc-dz's t90 ratio is >= 1 on every step."""
    sa = SurrogateArrays.of(models)
    cc = pack_controller(gpc_from_models(models, dead_zone=True))
    for m in DESIGN_MANEUVERS:
        if m.kind != "step":
            continue
        ref = m.reference(0.01)
        r = run_surrogate(cc, sa, ref, 0.0, np.zeros(ref.size), 0.0, 0.0)
        score = run_cost(m, r.y, r.motor_pwm, r.valve_pwm, 0.01, full_input_t90(sa, m.target_mpa))
        assert score.t90_ratio >= 1.0, m.name


def test_run_cost_on_a_hand_made_step() -> None:
    """A 5 MPa step reached at 0.3 s after the step (t90 full 0.2 s) and 0.1 MPa over:
    (0.3/0.2 - 1) + 0.2 * 2 % + 0.01 * 1 start + 0.05 * effort."""
    m = next(x for x in DESIGN_MANEUVERS if x.name == "step 5")
    n = int(round(m.duration_s / 0.01))
    t = np.arange(n) * 0.01
    y = np.where(t >= 0.4, 5.1, np.where(t > 0.1, 4.0 * (t - 0.1) / 0.3, 0.0))
    vm = np.where((t >= 0.1) & (t < 0.4), 1.0, 0.0)
    s = run_cost(m, y, vm, np.zeros(n), 0.01, 0.2)
    assert s.t90_ratio == pytest.approx(1.5)
    assert s.overshoot_pct == pytest.approx(2.0)
    assert s.motor_starts == 1
    assert s.cost == pytest.approx(0.5 + 0.2 * 2.0 + 0.01 + 0.05 * 0.3)


# ----------------------------------------------------------------- the search

def test_design_ranks_by_cost_and_holds_fixed_settings(models) -> None:
    grid = [replace(MOTOR_GPC, Np=n) for n in (8, 13, 20)]
    res = design(models, motor_grid=grid, valve_grid=[VALVE_GPC, *valve_candidates()[:2]])
    costs = [c.cost for c in res.ranked]
    assert costs == sorted(costs)
    assert len(res.ranked) == 3 + 3 - 1         # the best motor with VALVE_GPC tried once
    assert res.motor in grid
    assert all(len(c.per_model) == len(UNCERTAINTY) for c in res.ranked)
    for c in res.ranked:             # a candidate's cost: 0.5 mean + 0.5 worst
        assert c.cost == pytest.approx(0.5 * np.mean(c.per_model) + 0.5 * max(c.per_model))
    fixed = design(models, np_=10, nu=1, gamma=1.0, valve_grid=[VALVE_GPC])
    assert {(c.motor.Np, c.motor.Nu, c.motor.gamma) for c in fixed.ranked} == {(10, 1, 1.0)}


def test_the_full_search_beats_the_shipped_pair_on_its_own_cost(models) -> None:
    res = design(models)
    shipped = design(models, motor_grid=[MOTOR_GPC], valve_grid=[VALVE_GPC])
    assert res.best.cost <= shipped.best.cost
    assert res.controller().name == "gpc-dz"


# ----------------------------------------------------------------- controller files

def test_controller_file_round_trip(models, tmp_path: Path) -> None:
    res = design(models, motor_grid=[replace(MOTOR_GPC, gamma=0.3)], valve_grid=[VALVE_GPC])
    d = design_of(res, "m.toml", "a" * 64)
    path = write_design(tmp_path / "c.toml", d)
    back = load_design(path)
    assert back == d
    check_pair(back, path, "a" * 64, "m.toml")
    with pytest.raises(DesignFileError, match="designed on a model file with sha256"):
        check_pair(back, path, "b" * 64, "other.toml")


@pytest.mark.parametrize("old,new,match", [
    ("Np = 13", "Np = 0", r"motor\.Np must be a whole number >= 1"),
    ("Nu = 1  #", "Nu = 9  #", r"\[motor\] Nu must be a whole number in 1\.\.5"),
    ('format = "ehb-controller"', 'format = "ehb-models"', "it goes to --models"),
    ("hold_start = true", "hold_start = 1", r"motor\.hold_start must be true or false"),
    ("[valve]", "[valves]", r"valves is not a model-file field|valve is missing"),
    ("track_ramp_steps = 0", "track_ramp_steps = 99",
     r"\[motor\] track_ramp_steps must be a whole number in 0\.\.Np-1"),
    ("track_rate_mpa_s = 1.0", "track_rate_mpa_s = -2.0",
     r"\[motor\] track_rate_mpa_s must be a finite number > 0"),
])
def test_a_bad_controller_file_names_the_field(models, tmp_path: Path, old: str, new: str,
                                               match: str) -> None:
    res = design(models, motor_grid=[MOTOR_GPC], valve_grid=[VALVE_GPC])
    text = write_design(tmp_path / "c.toml", design_of(res, "m.toml", "a" * 64)).read_text()
    assert old in text
    (tmp_path / "bad.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(DesignFileError, match=match):
        load_design(tmp_path / "bad.toml")
    (tmp_path / "cut.toml").write_text(text[: len(text) // 2])
    with pytest.raises(DesignFileError, match="missing|not valid TOML"):
        load_design(tmp_path / "cut.toml")


def test_a_tracking_design_tries_the_tracking_mode(models, tmp_path: Path) -> None:
    """With ``track`` (and prediction) the search tries the best pair with the motor
    channel's tracking mode (``TRACK_GRID``) last and ranks it by the same cost; the other
    candidates are the search's without it; without ``track`` it never does, and
    ``track`` without prediction is refused. The mode travels in the controller file; a
    file written before it reads as off."""
    from ehb.control.prediction import PredictionSettings
    from ehb.design.search import TRACK_GRID

    grid = dict(motor_grid=[MOTOR_GPC], valve_grid=[VALVE_GPC])
    predicting = design(models, prediction=PredictionSettings(), **grid)
    assert {c.motor.track_ramp_steps for c in predicting.ranked} == {0}
    with pytest.raises(ValueError, match="needs a prediction"):
        design(models, track=True, **grid)
    res = design(models, prediction=PredictionSettings(), track=True, **grid)
    assert [c for c in res.ranked if not c.motor.track_ramp_steps] == list(predicting.ranked)
    short = design(models, prediction=PredictionSettings(), track=True,
                   motor_grid=[replace(MOTOR_GPC, Np=8)], valve_grid=[VALVE_GPC])
    assert sorted(c.motor.track_ramp_steps for c in short.ranked)[-1] == 7   # inside Np = 8
    with pytest.raises(ValueError, match="needs Nu <= 2"):
        design(models, nu=3, prediction=PredictionSettings(), track=True, **grid)
    tracked = [c for c in res.ranked if c.motor.track_ramp_steps]
    assert [c.motor.track_ramp_steps for c in tracked] == list(TRACK_GRID)
    assert res.best.cost == min(c.cost for c in res.ranked)
    untracked = min((c for c in res.ranked if not c.motor.track_ramp_steps),
                    key=lambda c: c.cost)
    assert tracked[0].motor == replace(untracked.motor, track_ramp_steps=TRACK_GRID[0])
    assert tracked[0].cost != untracked.cost          # the mode changes the runs it scores
    d = design_of(res, "m.toml", "a" * 64)
    d = replace(d, motor=replace(d.motor, track_ramp_steps=10, track_rate_mpa_s=2.5))
    path = write_design(tmp_path / "c.toml", d)
    assert load_design(path) == d
    old = "\n".join(line for line in path.read_text().splitlines()
                    if not line.startswith("track_"))
    (tmp_path / "old.toml").write_text(old + "\n")
    back = load_design(tmp_path / "old.toml")
    assert back.motor == replace(d.motor, track_ramp_steps=0, track_rate_mpa_s=1.0)


# ----------------------------------------------------------------- the command line

def test_design_cli_tracks_only_with_predict(model_toml: Path, tmp_path: Path,
                                             capsys) -> None:
    """``ehb design --predict --track`` ranks the tracking candidate (the table's
    ``track`` column, ``motor_track_ramp_steps`` in ``--json``); ``--track`` alone is
    refused with the reason, before anything is written."""
    from ehb.design.search import TRACK_GRID

    out = tmp_path / "ct.toml"
    assert main(["design", str(model_toml), "--predict", "--track", "--json", "--out",
                 str(out)]) == 0
    got = json.loads(capsys.readouterr().out)
    assert {c["motor_track_ramp_steps"] for c in got["candidates"]} == {0, *TRACK_GRID}
    assert load_design(out).motor.track_ramp_steps == got["chosen"]["motor_track_ramp_steps"]
    bad = tmp_path / "never.toml"
    assert main(["design", str(model_toml), "--track", "--out", str(bad)]) == 2
    assert "--track needs --predict" in capsys.readouterr().err
    assert not bad.exists()

def test_design_cli_writes_the_file_simulate_uses(models, model_toml: Path, tmp_path: Path,
                                                  capsys) -> None:
    out = tmp_path / "c.toml"
    assert main(["design", str(model_toml), "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["model_sha256"] == sha256_of(model_toml)
    assert got["candidates"][0] == got["chosen"]
    d = load_design(out)
    res = design(models)                     # the same search in memory
    assert (d.motor, d.valve) == (res.motor, res.valve)
    assert got["chosen"]["cost"] == res.best.cost

    assert main(["simulate", "--models", str(model_toml), "--design", str(out), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    maneuver = make_maneuver("step")
    mine = simulate(maneuver, res.controller(), PlantParams())
    from ehb.sim import compute_metrics

    expect = json.loads(json.dumps(compute_metrics(mine, maneuver).to_dict()))
    assert {k: sim[k] for k in expect} == expect


def test_design_cli_errors(model_toml: Path, tmp_path: Path, capsys) -> None:
    assert main(["design", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["design", str(model_toml), "--out", str(tmp_path / "c.json")]) == 2
    assert "suffix .toml" in capsys.readouterr().err
    assert main(["simulate", "--design", str(tmp_path / "c.toml")]) == 2
    assert "needs --models" in capsys.readouterr().err


def test_a_complex_slow_pair_moves_together(models) -> None:
    """A pressurising model with a lightly damped pair (as a soft-caliper variant of the
    wide family identifies): both poles' magnitude follows the time constant, the angle
    and the static gain stay (poles by numpy.roots)."""
    from ehb.lti import ARXModel

    r, th = 0.9912, 0.0382
    a = np.array([-2 * r * math.cos(th), r * r])
    m = ARXModel(a, np.array([0.0178, 0.0086]), 4, 0.01)
    q = perturb(replace(models, motor_model=m), Perturbation("t", slow_tau=0.7)).motor_model
    p = np.roots(np.concatenate([[1.0], q.a]))
    tau = -0.01 / math.log(r)
    np.testing.assert_allclose(np.abs(p), math.exp(-0.01 / (0.7 * tau)), rtol=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(np.angle(p))), [th, th], rtol=1e-9)
    assert q.b.sum() / (1 + q.a.sum()) == pytest.approx(m.b.sum() / (1 + m.a.sum()), rel=1e-12)


def test_worst_share_weights_the_worst_member(models) -> None:
    grid = [replace(MOTOR_GPC, Np=n) for n in (8, 20)]
    for w in (0.0, 1.0):
        res = design(models, motor_grid=grid, valve_grid=[VALVE_GPC], worst_share=w)
        for c in res.ranked:
            expect = max(c.per_model) if w == 1.0 else float(np.mean(c.per_model))
            assert c.cost == pytest.approx(expect)
    with pytest.raises(ValueError, match="worst_share"):
        design(models, motor_grid=grid, valve_grid=[VALVE_GPC], worst_share=1.5)


def test_a_predicting_design_travels_in_the_controller_file(models, model_toml: Path,
                                                            tmp_path: Path, capsys) -> None:
    """``ehb design --predict``: the file gets a [prediction] table, read back exactly, and
    ``ehb simulate --models --design`` runs the designed pair with that prediction (the
    numbers of the same controller built in memory)."""
    from ehb.control.prediction import PredictionSettings
    from ehb.sim import compute_metrics

    out = tmp_path / "cp.toml"
    assert main(["design", str(model_toml), "--out", str(out), "--predict", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    res = design(models, prediction=PredictionSettings())
    chosen = res.chosen_prediction
    assert chosen is not None and got["prediction"] == dataclasses.asdict(chosen)
    # the horizon and lead were searched on the stated grid, with every candidate ranked
    assert chosen.horizon_s in PREDICTION_GRID["horizon_s"]
    assert chosen.lead_s in PREDICTION_GRID["lead_s"]
    assert res.best.cost == min(c.cost for c in res.ranked)
    d = load_design(out)
    assert d.prediction == chosen
    assert "[prediction]" in out.read_text()
    assert main(["simulate", "--models", str(model_toml), "--design", str(out), "--maneuver",
                 "sine", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert res.controller().name == "gpc-dz+pred"
    sine = make_maneuver("sine")
    mine = compute_metrics(simulate(sine, res.controller(), PlantParams()), sine).to_dict()
    assert {k: sim[k] for k in mine} == json.loads(json.dumps(mine))
    text = out.read_text().replace(f"horizon_s = {chosen.horizon_s!r}", "horizon_s = -1.0")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(DesignFileError, match=r"\[prediction\] horizon_s must lie in"):
        load_design(tmp_path / "bad.toml")


def test_rcp_builds_the_designed_controller(models, model_toml: Path, tmp_path: Path,
                                            capsys) -> None:
    """``ehb rcp controller|run --models m.toml --design c.toml``: the bench's controller
    is the designed pair (its channels' settings are the file's), and a controller file
    of another model file is refused before the bench starts."""
    import argparse

    from ehb.cli_rcp import _controller

    out = tmp_path / "c.toml"
    res = design(models, motor_grid=[replace(MOTOR_GPC, Np=20, gamma=0.1)],
                 valve_grid=[replace(VALVE_GPC, Np=5)])
    write_design(out, design_of(res, model_toml.name, sha256_of(model_toml)))
    args = argparse.Namespace(models=str(model_toml), design=str(out), controller=None,
                              np=None, nu=None, gamma=None)
    ctrl = _controller(args, PlantParams())
    assert ctrl.motor.settings == res.motor and ctrl.valve.settings == res.valve
    other = tmp_path / "other.toml"
    other.write_text(model_toml.read_text() + "\n# another unit\n")
    assert main(["rcp", "run", "--threads", "--models", str(other), "--design", str(out),
                 "--duration", "0.2"]) == 2
    assert "designed on a model file with sha256" in capsys.readouterr().err
