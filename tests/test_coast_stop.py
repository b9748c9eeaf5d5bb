"""The coast stop (ehb.control.coast) and its coast gain (ehb.ident.coast).

References: the free response is checked against ``scipy.signal.lfilter`` run
over the whole input (the ARX of eq 17 as a transfer function, docs/model.md
§11); the coast gain by known-parameter recovery on a record whose coasts are a
known multiple of the model's; the controller against the same GPC pair
without it on the default plant (docs/model.md §28).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from ehb.cli import main
from ehb.control.coast import CoastSettings, CoastStop, free_response_peak
from ehb.control.compiled import pack_controller
from ehb.ident.coast import coast_gain
from ehb.ident.data import Dataset
from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap
from ehb.params import PlantParams
from ehb.sim.controllers import PlantModels, gpc_from_models, identified_models
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import make_maneuver
from ehb.sim.metrics import compute_metrics

#: a stable second-order model with a dead time, as eq 17 (poles 0.95 and 0.8)
MODEL = ARXModel(np.array([-1.75, 0.76]), np.array([0.04, 0.03]), 4, 0.01)


def _full_response(u: np.ndarray, model: ARXModel = MODEL) -> np.ndarray:
    return lfilter(model.B_full(), model.A(), u)


def test_free_response_peak_is_lfilters_response_to_zero_input() -> None:
    rng = np.random.default_rng(3)
    for j in (10, 25, 40):
        u = np.zeros(j + 80)
        u[:j] = rng.uniform(0.0, 1.0, j)                # past inputs, then zeros
        z = _full_response(u)
        got = free_response_peak(MODEL.a.tolist(), MODEL.b.tolist(), MODEL.delay_samples,
                                 z[:j + 1].tolist(), u[:j].tolist(), 60)
        want = max(z[j], float(np.max(z[j + 1:j + 61])))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def _record_with_coasts(kappa: float, n_stops: int = 5) -> Dataset:
    """Rises by the model at full input, each stop followed by a rest at which the
    pressure lands at kappa times the model's coast and holds (the check valves)."""
    y_parts, u_parts = [np.zeros(20)], [np.zeros(20)]
    for _ in range(n_stops):
        u_on = np.r_[np.zeros(10), np.ones(30)]
        z = _full_response(np.r_[u_on, np.zeros(80)])
        k = u_on.size                                   # the first step with u = 0
        peak = max(z[k], float(np.max(z[k + 1:k + 61])))
        land = z[k] + kappa * (peak - z[k])
        y_parts.append(np.r_[z[:k + 1], np.full(59, land)])
        u_parts.append(np.r_[u_on, np.zeros(60)])
    y, u = np.concatenate(y_parts), np.concatenate(u_parts)
    t = 0.01 * np.arange(y.size)
    return Dataset(t, u, np.zeros_like(u), y)


@pytest.mark.parametrize("kappa", [0.6, 0.85, 1.0, 1.2])
def test_coast_gain_recovers_a_known_gain(kappa: float) -> None:
    got = coast_gain(_record_with_coasts(kappa), MODEL, None)
    assert got is not None and got.stops == 5
    assert got.gain == pytest.approx(kappa, rel=1e-9)
    assert got.ratio_min == pytest.approx(kappa, rel=1e-9)


def test_coast_gain_needs_stops_and_the_models_rate() -> None:
    assert coast_gain(_record_with_coasts(0.8, n_stops=2), MODEL, None) is None
    ds = _record_with_coasts(0.8)
    with pytest.raises(ValueError, match="resample it first"):
        coast_gain(Dataset(ds.t * 2, ds.motor_pwm, ds.valve_pwm, ds.pressure), MODEL, None)


def test_the_output_map_is_undone_for_the_end_pressure() -> None:
    g = OutputMap(2.0, 1.0)
    cs = CoastStop(MODEL, InputMap.dead_zone(0.0), 1.0, g)
    cs.observe(3.0, 5.0)
    cs.applied(0.0)
    cs.observe(3.0, 5.0)
    # no input in flight and z at rest: the free response (poles inside the unit
    # circle) only falls, so the end is the present pressure, mapped back from z
    assert cs.end_pressure_mpa() == pytest.approx(3.0, rel=1e-12)
    # an input in flight: observe, decide, apply, as the controller does; the end
    # in z through g^-1, against lfilter's response to the pulse on the rest state
    cs.applied(1.0)                  # u(1) = 1 after z(1); then z(2) is observed
    cs.observe(3.0, 5.0)
    z0 = float(g(np.array([3.0]))[0])
    u = np.r_[0.0, 1.0, np.zeros(70)]
    zr = z0 * np.ones(u.size)
    a1, a2 = MODEL.a
    for k in range(3, u.size):       # the rest state's own free response, u = 0
        zr[k] = -a1 * zr[k - 1] - a2 * zr[k - 2]
    z = zr + _full_response(u)
    want = float(g.inverse(np.array([max(z[2], float(np.max(z[3:63])))]))[0])
    assert cs.end_pressure_mpa() == pytest.approx(want, rel=1e-12)


def test_default_plant_step_lands_without_overshoot() -> None:
    # the same GPC pair with and without the coast stop (docs/model.md §28); the
    # default plant's model coasts a little high (gain about 0.91)
    models = identified_models(PlantParams())
    assert models.motor_coast_gain is not None and 0.8 < models.motor_coast_gain < 1.0
    for target in (2.0, 5.0):
        man = make_maneuver("step", None, target)
        base = compute_metrics(simulate(man, gpc_from_models(models, dead_zone=True)), man)
        run = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True))
        stop = compute_metrics(run, man)
        # gpc-dz alone: 4.9 and 2.3 %; with the stop 0.2 and 0.0 % (docs/model.md §28)
        assert base.overshoot_pct > 2.0 and stop.overshoot_pct < 1.0
        # topped up to within the aim (2 %) and the noise, not left in eq 40's 5 % band
        assert run.pressure[-1] == pytest.approx(target, abs=0.02 * target + 0.03)
        assert stop.t90_s == pytest.approx(base.t90_s, abs=0.005)
        assert stop.motor_starts <= base.motor_starts + 1


def test_a_moving_reference_never_engages_it() -> None:
    models = identified_models(PlantParams())
    man = make_maneuver("ramp")
    a = simulate(man, gpc_from_models(models, dead_zone=True))
    b = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True))
    # the ramp moves until its hold: no stop before it, the same commands
    hold = np.flatnonzero(np.abs(np.diff(a.pressure_ref)) > 0)[-1] * a.dt_s
    early = a.t < hold
    np.testing.assert_array_equal(a.motor_pwm[early], b.motor_pwm[early])


def test_it_needs_a_coast_gain_and_has_no_compiled_twin() -> None:
    m = identified_models(PlantParams())
    bare = PlantModels(m.motor_model, m.motor_map, m.valve_model, m.valve_map)
    with pytest.raises(ValueError, match="no coast gain"):
        gpc_from_models(bare, dead_zone=True, coast_stop=True)
    ctrl = gpc_from_models(m, dead_zone=True, coast_stop=CoastSettings(aim=0.05))
    assert ctrl.name == "gpc-dz+stop" and ctrl.coast_stop is not None
    assert ctrl.coast_stop.settings.aim == 0.05
    # a dead zone that does not latch the motor would end the top-up after one step
    from ehb.control.split import MotorValveController
    from ehb.control.supervisor import ErrorDeadZone

    with pytest.raises(ValueError, match="latch_motor"):
        MotorValveController(ctrl.motor, ctrl.valve, ErrorDeadZone(), ctrl.motor_map,
                             ctrl.valve_map, coast_stop=ctrl.coast_stop)
    with pytest.raises(ValueError, match="no compiled twin"):
        pack_controller(ctrl)


@pytest.mark.parametrize("field,value", [("aim", -0.1), ("engage", 2.0), ("steady_s", -1.0),
                                         ("steady_mpa", float("nan"))])
def test_bad_settings_are_named(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"coast stop {field} must lie in"):
        CoastSettings(**{field: value})


def test_bad_gain_and_aim_above_engage_are_refused() -> None:
    with pytest.raises(ValueError, match="coast gain must lie in"):
        CoastStop(MODEL, InputMap.dead_zone(0.0), 0.0)
    with pytest.raises(ValueError, match="engage .* must be more than aim"):
        CoastSettings(aim=0.1, engage=0.1)


def test_simulate_coast_stop_flag(capsys) -> None:
    assert main(["simulate", "--maneuver", "step", "--target", "5", "--controller", "gpc-dz",
                 "--coast-stop", "--json"]) == 0
    import json

    got = json.loads(capsys.readouterr().out)
    assert got["overshoot_pct"] < 0.2                # gpc-dz alone: 2.3 % (docs/model.md §28)
    assert main(["simulate", "--maneuver", "step", "--controller", "pid-dz",
                 "--coast-stop"]) == 2
    assert "apply to the GPC controllers, not pid-dz" in capsys.readouterr().err


# ---------------------------------------------------------------- the controller's rules
# (docs/model.md §28), on the default plant; a quiet sensor where the rule is the point

def _quiet() -> PlantParams:
    return PlantParams().replace(sensor={"pressure_noise_mpa": 0.0})


def _starts(pwm: np.ndarray) -> np.ndarray:
    on = pwm > 0.0
    return np.flatnonzero(on[1:] & ~on[:-1]) + 1


def test_the_motor_stays_off_through_the_coast() -> None:
    # after the stop, no restart until the pressure already on its way has come
    # (no 10 ms blip and a channel reset instead of a coast): at least the model's
    # dead time plus its input order
    models = identified_models(PlantParams())
    wait = models.motor_model.delay_samples + models.motor_model.nb
    for seed in range(4):
        for target in (2.0, 5.0):
            man = make_maneuver("step", None, target)
            r = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True),
                         seed=seed)
            ctrl_pwm = r.motor_pwm[::10]                 # one value per control step
            on = ctrl_pwm > 0.0
            stop = int(np.flatnonzero(on[:-1] & ~on[1:])[0]) + 1
            assert not np.any(on[stop:stop + wait]), (seed, target)


def test_a_coast_that_ends_short_is_topped_up() -> None:
    # a quiet sensor: the coast of the default plant ends inside eq 40's 5 % band
    # (the model's coast, scaled, lands 2-3 % short); the top-up starts the motor
    # once more and ends within the aim
    models = identified_models(PlantParams())
    for target in (2.0, 5.0):
        man = make_maneuver("step", None, target)
        r = simulate(man, gpc_from_models(models, dead_zone=True, coast_stop=True),
                     _quiet())
        assert len(_starts(r.motor_pwm)) == 2
        assert r.pressure[-1] >= 0.98 * target - 0.01
        assert compute_metrics(r, man).overshoot_pct < 0.5


def test_every_new_step_gets_its_own_stop() -> None:
    # a pulse train to the same level and a step while the motor is still on: each
    # rise to a steady reference is stopped on its own coast
    from ehb.sim.maneuvers import Maneuver

    models = identified_models(PlantParams())
    t = np.array([0.0, 0.1, 0.101, 1.5, 1.501, 3.1, 3.101, 4.5, 4.501])   # jumps in 1 ms
    pulses = Maneuver("pulses", t, np.array([0, 0, 5, 5, 0, 0, 5, 5, 0.0]), 6.0,
                      "0-5-0-5 MPa")
    base = simulate(pulses, gpc_from_models(models, dead_zone=True), _quiet())
    stop = simulate(pulses, gpc_from_models(models, dead_zone=True, coast_stop=True),
                    _quiet())
    for t0, t1 in ((0.1, 1.5), (3.1, 4.5)):         # both pulses: each its own stop
        w = (base.t >= t0) & (base.t < t1)
        assert stop.pressure[w].max() < min(base.pressure[w].max(), 5.0 + 0.005)
    stairs = Maneuver("stairs", np.array([0.0, 0.1, 0.101, 0.3, 0.301]),
                      np.array([0.0, 0.0, 4.0, 4.0, 8.0]), 2.5,
                      "4 MPa, then 8 MPa while the motor still runs")
    base = simulate(stairs, gpc_from_models(models, dead_zone=True), _quiet())
    stop = simulate(stairs, gpc_from_models(models, dead_zone=True, coast_stop=True),
                    _quiet())
    assert stop.pressure.max() < min(base.pressure.max(), 8.0 + 0.01)


def test_no_dead_zone_and_nan_readings() -> None:
    models = identified_models(PlantParams())
    man = make_maneuver("step", None, 5.0)
    r = simulate(man, gpc_from_models(models, dead_zone=False, coast_stop=True), _quiet())
    assert r.pressure[-1] == pytest.approx(5.0, abs=0.1)   # topped up, not left short
    cs = CoastStop(models.motor_model, models.motor_map, 1.0)
    for _ in range(12):
        cs.observe(3.0, 5.0)
        cs.applied(1.0)
    cs.observe(float("nan"), 5.0)       # a lost reading: nothing is decided on it
    assert not cs.holds_motor(5.0, float("nan"))
    cs.observe(3.0, 0.0)
    assert not cs.holds_motor(0.0, 3.0)  # a 0 MPa reference is never stopped for


def test_coast_gain_leaves_out_stops_it_cannot_judge() -> None:
    ds = _record_with_coasts(0.8)
    uv = ds.valve_pwm.copy()
    k = int(np.flatnonzero((ds.motor_pwm[1:] == 0) & (ds.motor_pwm[:-1] > 0))[0]) + 1
    uv[k + 5] = 0.5                      # the valve acts in the first stop's rest
    got = coast_gain(Dataset(ds.t, ds.motor_pwm, uv, ds.pressure), MODEL, None)
    assert got is not None and got.stops == 4
    um = ds.motor_pwm.copy()
    um[k + 3] = 0.3                      # the motor starts again in the first rest
    got = coast_gain(Dataset(ds.t, um, ds.valve_pwm, ds.pressure), MODEL, None)
    assert got is not None and got.stops == 4
    # a record whose pressure falls after every stop: no gain in (0, 3]
    flat = ds.pressure.copy()
    for j in np.flatnonzero((ds.motor_pwm[1:] == 0) & (ds.motor_pwm[:-1] > 0)) + 1:
        flat[j + 1:j + 60] = flat[j] - 0.5
    assert coast_gain(Dataset(ds.t, ds.motor_pwm, ds.valve_pwm, flat), MODEL, None) is None


def test_a_design_without_coast_gain_fails_alone() -> None:
    # the family benchmark builds each design on its own: models without a coast
    # gain lose the coast-stop column only
    from ehb.experiments.family import DESIGNED, STOPPING, designed_controllers

    m = identified_models(PlantParams())
    bare = PlantModels(m.motor_model, m.motor_map, m.valve_model, m.valve_map)
    got = designed_controllers(bare, (DESIGNED, STOPPING))
    assert set(got) == {DESIGNED, STOPPING}
    assert not isinstance(got[DESIGNED], str)
    assert isinstance(got[STOPPING], str) and "no coast gain" in got[STOPPING]


def test_the_bench_runs_it(capsys) -> None:
    # the same controller on the two-node bench, in lockstep (the same run every
    # time): gpc-dz's 8 MPa step overshoots 1.8 % there, with the coast stop not
    import json

    got = {}
    for flag in ([], ["--coast-stop"]):
        assert main(["rcp", "run", "--lockstep", "--controller", "gpc-dz", "--maneuver", "step",
                     "--duration", "1.5", "--json", *flag]) == 0
        got[bool(flag)] = json.loads(capsys.readouterr().out)
    assert got[False]["overshoot_pct"] > 1.0 and got[True]["overshoot_pct"] < 0.2
    assert got[True]["t90_s"] == pytest.approx(got[False]["t90_s"], abs=0.005)


def test_a_coast_that_would_carry_past_is_bled_before_the_band_opens_the_valve() -> None:
    # the default plant's models on a plant with 2.5 times the rotor inertia: the
    # run-down carries the 5 MPa step's coast past the prediction made at the stop
    # (11.3 % over with the bleed off). During the coast the prediction from the
    # readings so far passes the reference by more than the bleed (6 %): the valve
    # opens while the pressure is still inside eq 40's 5 % band, and the peak is lower
    models = identified_models(PlantParams())
    heavy = PlantParams().replace(motor={"inertia_kgm2": 2.5 * PlantParams().motor.inertia_kgm2})
    man = make_maneuver("step", None, 5.0)
    runs = {b: simulate(man, gpc_from_models(models, dead_zone=True,
                                             coast_stop=CoastSettings(bleed=b)), heavy)
            for b in (1.0, 0.06)}
    off, on = (compute_metrics(runs[b], man) for b in (1.0, 0.06))
    assert on.overshoot_pct < off.overshoot_pct - 1.0
    r = runs[0.06]
    first = int(np.flatnonzero(r.valve_pwm > 0.0)[0])
    assert r.motor_pwm[first] == 0.0                      # in the coast
    assert r.pressure_measured[first] < 1.05 * 5.0        # before the band would open it
    first_off = int(np.flatnonzero(runs[1.0].valve_pwm > 0.0)[0])
    assert first < first_off
    cs = CoastStop(models.motor_model, models.motor_map, 1.0)
    cs.observe(3.0, 5.0)
    assert cs.bleed_pressure(5.0) is None                 # no stop, no bleed


def _record_with_pulses(gain, lengths=(3, 5, 8, 12, 20, 30, 40), repeats: int = 2) -> Dataset:
    """Full-input pulses of the given lengths (control steps) from rest, each stop's
    coast landing at ``gain(e)`` times the model's (``e``: the model's predicted end)
    and holding."""
    y_parts, u_parts = [np.zeros(20)], [np.zeros(20)]
    for _ in range(repeats):
        for n_on in lengths:
            u_on = np.r_[np.zeros(10), np.ones(n_on)]
            z = _full_response(np.r_[u_on, np.zeros(80)])
            k = u_on.size
            peak = max(z[k], float(np.max(z[k + 1:k + 61])))
            land = z[k] + gain(peak) * (peak - z[k])
            y_parts.append(np.r_[z[:k + 1], np.full(59, land)])
            u_parts.append(np.r_[u_on, np.zeros(60)])
    y, u = np.concatenate(y_parts), np.concatenate(u_parts)
    return Dataset(0.01 * np.arange(y.size), u, np.zeros_like(u), y)


def _model_end(n_on: int) -> float:
    u_on = np.r_[np.zeros(10), np.ones(n_on)]
    z = _full_response(np.r_[u_on, np.zeros(80)])
    return max(z[u_on.size], float(np.max(z[u_on.size + 1:u_on.size + 61])))


def test_coast_schedule_recovers_a_known_gain_curve() -> None:
    # known-parameter recovery: pulses of 3 to 40 steps whose coasts land at a known
    # share of the model's, a quadratic in ln(predicted end) (docs/model.md §28: as
    # on the family, a short pulse's coast is a small share of the linear model's)
    def curve(e: float) -> float:
        return 0.55 + 0.25 * np.log(e) - 0.03 * np.log(e) ** 2

    lengths = (3, 5, 8, 12, 20, 30, 40)
    got = coast_gain(_record_with_pulses(curve, lengths), MODEL, None)
    assert got is not None and got.stops == 2 * len(lengths)
    ends = [_model_end(n) for n in lengths]
    assert got.schedule_end_mpa == pytest.approx(ends, rel=1e-9)     # a knot per length
    assert got.schedule_gain == pytest.approx([curve(e) for e in ends], rel=1e-9)
    assert got.schedule_gain[0] < got.schedule_gain[-1]
    # stops of one length (the bench plan's runs to 8 MPa) give the one gain only
    one = coast_gain(_record_with_coasts(0.85), MODEL, None)
    assert one is not None and one.schedule_end_mpa == () and one.schedule_gain == ()
    # ends that do not span a factor 2: no schedule either
    near = coast_gain(_record_with_pulses(curve, (30, 40)), MODEL, None)
    assert near is not None and _model_end(40) < 2.0 * _model_end(30)
    assert near.schedule_end_mpa == ()


def test_the_schedule_leaves_out_ends_at_or_below_zero_and_curves_out_of_range() -> None:
    from ehb.ident.coast import SCHEDULE_MIN_END_MPA, _schedule

    cp = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    cm = 0.6 * cp
    # predicted ends at or below 0 (readings far below 0) cannot key ln(end): left
    # out, never an error; the rest still spans a factor 2 and gives the schedule
    ends, gains, _ = _schedule(np.array([-0.5, 0.0, SCHEDULE_MIN_END_MPA, 1.0, 2.0, 4.0]),
                               cp, cm)
    assert ends == pytest.approx((1.0, 2.0, 4.0)) and gains == pytest.approx((0.6,) * 3)
    # fewer than three usable stops: none
    assert _schedule(np.array([-1.0, -0.5, 0.0, 0.05, 1.0, 4.0]), cp, cm)[:2] == ((), ())
    # a curve that leaves (0, 3] at a knot: no schedule (the one gain stays)
    e = np.array([1.0, 1.5, 2.0, 3.0, 4.0, 6.0])
    assert _schedule(e, cp, np.array([0.5, 1.0, 2.0, 3.0, 3.5, 4.0]))[:2] == ((), ())
    assert _schedule(e, cp, np.array([0.5, 0.3, 0.1, -0.1, -0.2, -0.3]))[:2] == ((), ())


def test_the_full_rise_interpolates_the_schedule_in_ln_end() -> None:
    # reference: numpy.interp on ln(end), held at the ends (what the docs state)
    ends, gains = (1.5, 3.0, 8.0, 12.0), (0.3, 0.6, 0.9, 0.85)
    full = CoastStop(MODEL, InputMap.dead_zone(0.0), 0.8, None,
                     CoastSettings(full_rise=True), (ends, gains))
    channel = CoastStop(MODEL, InputMap.dead_zone(0.0), 0.8, None, CoastSettings(),
                        (ends, gains))
    for e in (0.5, 1.5, 2.0, 3.0, 5.0, 8.0, 10.0, 12.0, 20.0):
        want = float(np.interp(np.log(e), np.log(ends), gains))
        assert full.gain_at(e) == pytest.approx(want, rel=1e-12)
        assert channel.gain_at(e) == 0.8          # the channel's rise keeps the one gain
    assert CoastStop(MODEL, InputMap.dead_zone(0.0), 0.8, None,
                     CoastSettings(full_rise=True)).gain_at(5.0) == 0.8
    for bad, why in ((((1.0,), (0.5,)), "at least two"),
                     (((3.0, 1.0), (0.5, 0.6)), "positive and increasing"),
                     (((1.0, 2.0), (0.5, 4.0)), "gains must lie in"),
                     (((1.0, 2.0), (0.5,)), "as many gains as ends"),
                     (((), ()), "an empty coast gain schedule")):
        with pytest.raises(ValueError, match=why):
            CoastStop(MODEL, InputMap.dead_zone(0.0), 0.8, None, None, bad)


def test_the_schedule_sets_the_predicted_end() -> None:
    # the end a stop predicts is y + gain(peak) (peak - y): with a schedule that is
    # 0.5 at every end the full rise predicts half the one-gain coast of 1.0
    one = CoastStop(MODEL, InputMap.dead_zone(0.0), 1.0, None, CoastSettings(full_rise=True))
    half = CoastStop(MODEL, InputMap.dead_zone(0.0), 1.0, None, CoastSettings(full_rise=True),
                     ((1e-3, 1e3), (0.5, 0.5)))
    for cs in (one, half):
        cs.observe(0.0, 5.0)
        for _ in range(12):
            cs.applied(1.0)
            cs.observe(0.0, 5.0)
    assert one.end_pressure_mpa() > 0.1
    assert half.end_pressure_mpa() == pytest.approx(0.5 * one.end_pressure_mpa(), rel=1e-12)


def test_the_report_says_why_the_stops_gave_no_schedule() -> None:
    # the identification report names the reason: stops of one length (the paper's
    # runs to 8 MPa) do not span the predicted ends; stops that span them but whose
    # coast falls off as steeply as the family's low end (a 30 ms pulse's coast about a
    # fifth of the model's, docs/model.md §28) turn the fitted quadratic negative
    from types import SimpleNamespace

    from ehb.ident.coast import CoastGain, _schedule
    from ehb.ident.report import coast_line

    one = coast_gain(_record_with_coasts(0.85), MODEL, None)
    assert one is not None and one.schedule_refused == "span"
    assert "do not span" in coast_line(SimpleNamespace(coast=one))

    def steep(e: float) -> float:
        return float(np.exp(-2.5 + 3.0 * np.log(e) - 0.8 * np.log(e) ** 2))

    refused = coast_gain(_record_with_pulses(steep), MODEL, None)
    assert refused is not None and refused.schedule_end_mpa == ()
    assert refused.schedule_refused == "range"
    line = coast_line(SimpleNamespace(coast=refused))
    assert "leaves (0, 3]" in line and "do not span" not in line

    def mild(e: float) -> float:
        return 0.55 + 0.25 * np.log(e) - 0.03 * np.log(e) ** 2

    kept = coast_gain(_record_with_pulses(mild), MODEL, None)
    assert kept is not None and kept.schedule_end_mpa and kept.schedule_refused == ""
    ones = np.ones(2)
    assert _schedule(np.array([1.0, 4.0]), ones, 0.5 * ones)[2] == "few"
    # a model file keeps no reason: the same gain compares equal whatever was said
    assert refused == CoastGain(refused.gain, refused.stops, refused.ratio_min,
                                refused.ratio_max)
    with pytest.raises(ValueError, match="schedule_refused must be one of"):
        CoastGain(0.8, 3, 0.7, 0.9, schedule_refused="steep")
    with pytest.raises(ValueError, match="has no refusal"):
        CoastGain(0.8, 3, 0.7, 0.9, (1.0, 2.0), (0.5, 0.6), schedule_refused="span")
