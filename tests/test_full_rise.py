"""The coast stop's full-power rise (``CoastSettings(full_rise=True)``, ``--full-rise``).

References: the physical limit of a step's rise is the same plant at full motor
PWM from rest (``ehb.sim.limits.time_optimal_t90``; for an input bounded to
[0, 1] that only ever pushes the pressure up, full input until a switch is the
time-optimal rise, Pontryagin's bang-bang principle, e.g. Kirk, *Optimal
Control Theory*, ch. 5); the last step's share by the free response of the ARX
model (eq 17) run through ``scipy.signal.lfilter`` (docs/model.md §11, §28).
"""

from __future__ import annotations

import json

import numpy as np
from scipy.signal import lfilter

from ehb.cli import main
from ehb.control.coast import CoastSettings, CoastStop
from ehb.lti import ARXModel
from ehb.maps import InputMap
from ehb.params import PlantParams
from ehb.sim.controllers import gpc_from_models, identified_models
from ehb.sim.limits import time_optimal_t90
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import make_maneuver
from ehb.sim.metrics import compute_metrics

#: a stable second-order model with a dead time, as eq 17 (poles 0.95 and 0.8)
MODEL = ARXModel(np.array([-1.75, 0.76]), np.array([0.04, 0.03]), 4, 0.01)
FULL_RISE = CoastSettings(full_rise=True)


def _peak_after(u: np.ndarray, j: int) -> float:
    """The model's highest output from step j on, inputs ``u`` (zeros after them)."""
    z = lfilter(MODEL.B_full(), MODEL.A(), np.r_[u, np.zeros(80)])
    return float(np.max(z[j:j + 61]))


def test_the_last_step_lands_the_predicted_coast_on_the_aim() -> None:
    # a linear map (u = v) and gain 1: the stop's prediction is the model's own
    # free response; full input from rest until the next full step would carry the
    # coast past the aim, then the share of one that lands it there
    cs = CoastStop(MODEL, InputMap.dead_zone(0.0), 1.0, settings=FULL_RISE)
    ref = 5.0
    aim = (1.0 - FULL_RISE.aim) * ref
    for _ in range(12):                 # at rest, then the step
        cs.observe(0.0, 0.0)
        cs.applied(0.0)
    u: list[float] = []
    z = np.zeros(1)
    for j in range(200):
        cs.observe(float(z[j]), ref)
        if cs.holds_motor(ref, float(z[j])):
            break                           # the stop: its prediction reached the aim
        share = cs.rise_input(ref)
        assert share is not None
        u.append(share)
        cs.applied(share)
        z = lfilter(MODEL.B_full(), MODEL.A(), np.r_[u, 0.0])
    j = len(u)
    assert cs.stopped and cs.rise_input(ref) is None
    # full input until the last step, then a share of one, then the stop
    first = j - 1
    assert first >= 5 and all(x == 1.0 for x in u[:first]) and 0.0 < u[first] < 1.0
    # where the coast really ends, by lfilter: on the aim, never past it. The share
    # interpolates between a stop now and one more full step; the peak, a maximum
    # of responses linear in the share, is convex in it, so the interpolation errs
    # short (here by 0.03 % of the step) and is exact while the peak's step stays
    peak = _peak_after(np.array(u), j)
    assert aim - 0.001 * ref < peak <= aim + 1e-12
    # a stop one step earlier, or a full last step, would have missed it either way
    head = u[:first]
    assert _peak_after(np.array(head + [0.0]), first + 1) < aim
    assert _peak_after(np.array(head + [1.0]), first + 1) > aim


def test_default_plant_rises_at_full_pwm_to_the_physical_limit() -> None:
    # 8 and 12 MPa steps, three sensor seeds: full PWM from the step until at most
    # two shortened steps before the stop; t90 within 2 % of the full-PWM rise
    # (the channel's own rise: 12 % over at 8 MPa), without overshoot
    models = identified_models(PlantParams())
    for target in (8.0, 12.0):
        man = make_maneuver("step", None, target)
        limit = time_optimal_t90(PlantParams(), target)
        channel = compute_metrics(
            simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True)), man)
        for seed in range(3):
            r = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=FULL_RISE),
                         seed=seed)
            got = compute_metrics(r, man)
            pwm, ref = r.motor_pwm[::10], r.pressure_ref[::10]      # per control step
            j0 = int(np.flatnonzero(ref > 0.0)[0])
            stop = j0 + int(np.flatnonzero(pwm[j0:] == 0.0)[0])
            assert np.all(pwm[j0:stop - 2] == 1.0), (target, seed)
            assert np.all(pwm[stop - 2:stop] > 0.0)
            assert got.t90_s <= 1.02 * limit < channel.t90_s, (target, seed)
            assert got.overshoot_pct < 0.5, (target, seed)


def test_a_step_may_be_stopped_before_steady_s() -> None:
    # the reference counts as steady from its step on: a 2 MPa step's full rise on
    # the default plant stops 50-60 ms after the step, inside steady_s (0.1 s)
    models = identified_models(PlantParams())
    man = make_maneuver("step", None, 2.0)
    r = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=FULL_RISE))
    pwm, ref = r.motor_pwm[::10], r.pressure_ref[::10]
    j0 = int(np.flatnonzero(ref > 0.0)[0])
    stop = j0 + int(np.flatnonzero(pwm[j0:] == 0.0)[0])
    assert 0 < (stop - j0) * 0.01 < FULL_RISE.steady_s
    assert compute_metrics(r, man).overshoot_pct < 3.0


def test_moving_references_never_get_it() -> None:
    # a ramp is never a step's rise: the same commands as the channel's stop
    models = identified_models(PlantParams())
    man = make_maneuver("ramp")
    a = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True))
    b = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=FULL_RISE))
    np.testing.assert_array_equal(a.motor_pwm, b.motor_pwm)


def test_full_rise_flag(capsys) -> None:
    got = {}
    for flag in ("--coast-stop", "--full-rise"):
        assert main(["simulate", "--maneuver", "step", "--target", "8", "--controller",
                     "gpc-dz", flag, "--json"]) == 0
        got[flag] = json.loads(capsys.readouterr().out)
    # the channel's rise against full PWM (t90 0.255 and 0.230 s; docs/model.md §28)
    assert got["--full-rise"]["t90_s"] < got["--coast-stop"]["t90_s"] - 0.01
    assert got["--full-rise"]["overshoot_pct"] < 0.5
    assert gpc_from_models(identified_models(PlantParams()), dead_zone=True,
                           coast_stop=FULL_RISE).name == "gpc-dz+rise"
    assert main(["simulate", "--maneuver", "step", "--controller", "pid-dz",
                 "--full-rise"]) == 2
    assert "--full-rise apply to the GPC controllers, not pid-dz" in capsys.readouterr().err


def _rise_on(plant_gain: float, settings: CoastSettings, ref: float = 2.0, n: int = 400
             ) -> tuple[list[str], list[float], np.ndarray, CoastStop]:
    """A step to ``ref`` on a plant with ``plant_gain`` of the model's gain, driven as
    ``MotorValveController`` calls the stop with no dead zone (the supervisor asks for
    the motor below the reference): the stop holds it, or the full rise drives, or
    else the channel would (the top-up, where this ends). The phases, the inputs,
    the plant's output over them and after, and the stop."""
    cs = CoastStop(MODEL, InputMap.dead_zone(0.0), 1.0, settings=settings)
    for _ in range(12):
        cs.observe(0.0, 0.0)
        cs.applied(0.0)
    u: list[float] = []
    z = np.zeros(1)
    phases: list[str] = []
    B = np.r_[np.zeros(1 + MODEL.delay_samples), plant_gain * MODEL.b]
    for j in range(n):
        cs.observe(float(z[j]), ref)
        if cs.holds_motor(ref, float(z[j])):
            share = 0.0
            phases.append("stop")
        else:
            rise = cs.rise_input(ref)
            if rise is None:
                phases.append("top-up")
                break
            share = rise
            phases.append("rise")
        u.append(share)
        cs.applied(share)
        z = lfilter(B, MODEL.A(), np.r_[u, 0.0])
    return phases, u, lfilter(B, MODEL.A(), np.r_[u, np.zeros(80)]), cs


def test_a_coast_far_short_gets_one_more_full_rise() -> None:
    # the plant: the model with 0.6 of its gain, so each coast ends 40 % short of
    # the model's (more than engage, 10 %): a second full rise with its own stop,
    # then, the second coast short again, the channel's top-up, not a third rise
    # (ref 2 MPa; the plant's full input holds 4.2)
    phases, u, _, _ = _rise_on(0.6, FULL_RISE)
    # rise, stop (the coast), rise again, stop, then the top-up
    runs = [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]]
    assert runs == ["rise", "stop", "rise", "stop", "top-up"], runs
    # the slow plant keeps the prediction short of the aim after the shortened
    # step: shares go on for at most the model's dead time and input order
    short = sum(1 for p, x in zip(phases[:len(u)], u, strict=True) if p == "rise" and x < 1.0)
    assert 0 < short <= 2 * (MODEL.delay_samples + MODEL.nb + 1)


def test_the_second_rise_scales_the_coast_gain_by_the_first_coasts_shortfall() -> None:
    # the plant of the test above (0.6 of the model's gain): its first coast ends
    # far short, so a second full rise follows. With adapt that rise predicts its
    # coast with the gain scaled by what the first coast showed (about 0.6 here),
    # floored at 1 - adapt = 0.8, so it runs longer and its coast ends nearer the aim
    # than with the gain as identified (adapt 0), and still short of it: 0.8 is
    # more than the plant's 0.6. The next reference starts from the identified gain.
    ref = 2.0
    aim = (1.0 - FULL_RISE.aim) * ref
    ends = {}
    for adapt in (0.0, FULL_RISE.adapt):
        phases, _, z, cs = _rise_on(0.6, CoastSettings(full_rise=True, adapt=adapt), ref)
        runs = [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]]
        assert runs == ["rise", "stop", "rise", "stop", "top-up"], runs
        ends[adapt] = float(np.max(z))
        assert cs._scale == 1.0 - adapt                       # the floor (never up)
        cs.observe(float(z[-1]), 2.0 * ref)                   # a new step
        assert cs._scale == 1.0
    assert ends[0.0] < ends[FULL_RISE.adapt] < aim
    assert aim - ends[FULL_RISE.adapt] < 0.75 * (aim - ends[0.0])
    # a plant as strong as its model: the first coast lands, nothing to scale
    _, _, _, cs = _rise_on(1.0, FULL_RISE, ref)
    assert cs._scale == 1.0
