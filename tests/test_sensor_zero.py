"""The pressure sensor's zero and noise at rest (ehb.ident.zero) and what the controllers do
with them (docs/model.md §29).

References: the median and the 84.13th percentile of a normal N(mu, sd^2) are mu
and mu + sd (``scipy.stats.norm.ppf``); the mean of a normal noise clipped at 0
from mu = 0 is the half-normal's sd / sqrt(2 pi); known-parameter recovery on
records drawn with a known zero and noise, above 0 and below it (where the clipped
readings are fitted as censored ones, Tobin 1958); the compiled twin against the Python
controller (``tests/test_compiled_loop.py``'s bound).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm

from ehb.control.compiled import pack_controller
from ehb.ident.data import Dataset
from ehb.ident.modelfile import parse_models
from ehb.ident.zero import SensorZero, sensor_zero
from ehb.params import PlantParams
from ehb.sim.compiled import simulate_compiled
from ehb.sim.controllers import (
    DEAD_ZONE,
    dead_zone_for,
    gpc_from_models,
    identified_models,
)
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import Maneuver, make_maneuver


def _rest_record(zero: float, sd: float, n: int = 300, resolution: float = 0.0,
                 seed: int = 0) -> Dataset:
    """n readings at rest (clipped at 0, as the sensor), then a motor command."""
    rng = np.random.default_rng(seed)
    y = zero + sd * rng.standard_normal(n + 50)
    if resolution > 0.0:
        y = resolution * np.round(y / resolution)
    y = np.clip(y, 0.0, None)
    um = np.r_[np.zeros(n), np.full(50, 0.5)]
    t = 0.001 * np.arange(n + 50)
    return Dataset(t, um, np.zeros(n + 50), y)


def test_zero_and_noise_recovered_from_a_known_sensor() -> None:
    # the median and the 84.13th percentile of N(0.06, 0.02^2): 0.06 and 0.08
    # (norm.ppf(0.8413) = 1.0); 3000 readings: a median's standard error
    # sqrt(pi/2) 0.02 / sqrt(3000) = 0.00046 MPa
    assert norm.ppf(0.8413) == pytest.approx(1.0, abs=1e-3)
    z = sensor_zero(_rest_record(0.06, 0.02, n=3000))
    assert z is not None and z.samples == 3000
    assert z.zero_mpa == pytest.approx(0.06, abs=4 * 0.00046)
    assert z.noise_mpa == pytest.approx(0.02, rel=0.1)
    assert z.correction_mpa == z.zero_mpa


def test_the_clipping_at_zero_is_not_a_zero_error() -> None:
    # a calibrated sensor (zero 0): its mean reading at rest is the half-normal's
    # sd / sqrt(2 pi) = 0.008 MPa, its median 0, so nothing is corrected
    rec = _rest_record(0.0, 0.02, n=3000)
    mean = float(np.mean(rec.pressure[:3000]))
    assert mean == pytest.approx(0.02 / math.sqrt(2 * math.pi), rel=0.1)
    z = sensor_zero(rec)
    assert z is not None and z.zero_mpa == 0.0 and z.correction_mpa == 0.0
    # a zero below 0 reads as 0 at rest: not seen
    z = sensor_zero(_rest_record(-0.05, 0.01))
    assert z is not None and z.zero_mpa == 0.0 and z.correction_mpa == 0.0


def test_a_calibrated_quantised_sensor_is_never_corrected() -> None:
    # the built-in sensor (noise 0.02 MPa, 12-bit step 0.0061 MPa, 300 readings): when
    # fewer than half its readings round to 0 the median is one step, 0.0061 MPa,
    # above three standard errors (0.0043 MPa) but not above a step; 200 seeds
    zs = [sensor_zero(_rest_record(0.0, 0.02, resolution=0.0061, seed=s)) for s in range(200)]
    assert all(z is not None and z.correction_mpa == 0.0 for z in zs)
    assert any(z is not None and z.zero_mpa > 0.0 for z in zs)        # the case arises
    # rounding makes more than half its readings 0 (norm.cdf(0.00305 / 0.02) = 56 %), yet
    # the zero and the noise stay the median's and the percentiles': no fit is taken
    assert all(z is not None and z.zero_mpa >= 0.0 for z in zs)
    assert all(z is not None and z.step_mpa == pytest.approx(0.0061) for z in zs)
    # a zero of 0.06 MPa (ten steps) is corrected on every seed
    zs = [sensor_zero(_rest_record(0.06, 0.02, resolution=0.0061, seed=s)) for s in range(50)]
    assert all(z is not None and abs(z.correction_mpa - 0.06) <= 0.0061 for z in zs)


@pytest.mark.parametrize(("zero", "sd"), [(-0.03, 0.03), (-0.02, 0.02)])
def test_a_zero_below_0_is_fitted_on_the_readings_above_it(zero: float, sd: float) -> None:
    # known-parameter recovery: a sensor reading `zero` low with noise `sd` (the built-in
    # sensor's 12-bit step) reads 0 at rest on norm.cdf(-zero / sd) = 84 % of its 300
    # readings; the censored normal fit (Tobin 1958; scipy.stats.CensoredData) on the
    # rest recovers both, 50 seeds: the mean within 0.003 MPa (its standard error about
    # 0.001), each within 0.035 MPa, every one corrected (below 0: subtracted, the
    # readings raised)
    assert norm.cdf(-zero / sd) == pytest.approx(0.841, abs=1e-3)
    zs = [sensor_zero(_rest_record(zero, sd, resolution=0.0061, seed=s)) for s in range(50)]
    got = np.array([z.zero_mpa for z in zs if z is not None])
    noise = np.array([z.noise_mpa for z in zs if z is not None])
    assert got.size == 50
    assert abs(got.mean() - zero) <= 0.003
    assert np.all(np.abs(got - zero) <= 0.035)
    assert abs(noise.mean() - sd) <= 0.1 * sd
    assert all(z is not None and z.correction_mpa == z.zero_mpa < 0.0 for z in zs)


def test_the_fits_standard_error_is_its_spread_over_seeds() -> None:
    # the observed information's standard error of the fitted zero (the Hessian of the
    # censored log-likelihood) against the spread of the fit over 200 seeds: within 20 %
    import ehb.ident.zero as zmod

    seen: list[tuple[float, float]] = []
    real = zmod._loc_standard_error

    def spy(*args):
        se = real(*args)
        seen.append((args[0], se))
        return se

    zmod._loc_standard_error = spy
    try:
        for s in range(200):
            sensor_zero(_rest_record(-0.03, 0.03, resolution=0.0061, seed=s))
    finally:
        zmod._loc_standard_error = real
    locs = np.array([x for x, _ in seen])
    ses = np.array([e for _, e in seen])
    assert locs.size == 200
    assert float(np.median(ses)) == pytest.approx(float(np.std(locs)), rel=0.2)


def test_what_is_not_noise_at_rest_is_not_fitted() -> None:
    # a record that starts while the pressure still bleeds off (0.3 exp(-t / 8 ms) on a
    # sensor 0.05 MPa low): all its readings above 0 come first, and it is no zero
    rec = _rest_record(-0.05, 0.01, resolution=0.0061)
    y = rec.pressure.copy()
    y[:300] = np.clip(0.0061 * np.round((y[:300] + 0.3 * np.exp(-rec.t[:300] / 0.008))
                                        / 0.0061), 0.0, None)
    z = sensor_zero(Dataset(rec.t, rec.motor_pwm, rec.valve_pwm, y))
    assert z is not None and z.zero_mpa == 0.0 and z.correction_mpa == 0.0
    # 285 readings of 0 and 15 spikes of 0.2-0.25 MPa spread over the rest: no noise of a
    # size that leaves 95 % at 0 gives them
    y = np.r_[np.zeros(300), np.full(50, 1.0)]
    y[np.arange(15) * 20] = np.linspace(0.2, 0.25, 15)
    z = sensor_zero(Dataset(rec.t, rec.motor_pwm, rec.valve_pwm, y))
    assert z is not None and z.zero_mpa == 0.0 and z.correction_mpa == 0.0
    # a sensor that reads below 0 does not clip: its median is its zero, as before
    rec = _rest_record(-0.03, 0.02, resolution=0.0061)
    free = np.round((-0.03 + 0.02 * np.random.default_rng(0).standard_normal(350))
                    / 0.0061) * 0.0061
    z = sensor_zero(Dataset(rec.t, rec.motor_pwm, rec.valve_pwm, free))
    assert z is not None and z.zero_mpa == float(np.median(free[:300]))


def test_a_zero_inside_the_noise_is_not_corrected() -> None:
    # 3 standard errors of a median of 300 readings with sd 0.03: 0.0065 MPa
    assert SensorZero(0.006, 0.03, 300).correction_mpa == 0.0
    assert SensorZero(0.007, 0.03, 300).correction_mpa == 0.007


def test_no_zero_without_a_rest_at_zero() -> None:
    assert sensor_zero(_rest_record(0.06, 0.02, n=50)) is None       # 50 ms of rest
    rec = _rest_record(0.06, 0.02)
    y = rec.pressure.copy()
    y[10] = math.nan
    assert sensor_zero(Dataset(rec.t, rec.motor_pwm, rec.valve_pwm, y)) is None
    # a record that starts with 2 MPa in the wheels: not a zero error
    assert sensor_zero(_rest_record(2.0, 0.02)) is None
    with pytest.raises(ValueError, match="sensor zero_mpa must lie in"):
        SensorZero(0.5, 0.02, 300)
    with pytest.raises(ValueError, match="sensor noise_mpa must lie in"):
        SensorZero(0.05, 0.5, 300)


def test_the_built_in_plant_reads_zero_and_keeps_its_dead_zone() -> None:
    # the built-in sensor (zero 0, noise 0.02 MPa): no correction, and 2.5 times its
    # measured noise is inside the 0.05 MPa floor, so the GPC is what it was
    models = identified_models(PlantParams())
    assert models.sensor_zero_mpa == 0.0
    assert 0.0 < models.sensor_noise_mpa < DEAD_ZONE.floor_mpa / 2.5
    assert dead_zone_for(models) is DEAD_ZONE
    assert gpc_from_models(models, dead_zone=True).sensor_zero_mpa == 0.0
    noisy = replace(models, sensor_noise_mpa=0.04)
    assert dead_zone_for(noisy).floor_mpa == pytest.approx(0.1)


def _offset_plant(offset: float) -> PlantParams:
    return PlantParams().replace(sensor={"pressure_offset_mpa": offset})


def test_the_model_file_keeps_it_and_refuses_bad_values() -> None:
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.modelfile import model_file_from_results, models_toml, provenance_of

    ds = run_bench(_offset_plant(0.08), BenchSettings(seed=1))
    stages = [identify_pressurize(ds), identify_depressurize(ds)]
    z = stages[0].sensor_zero
    assert z is not None and z.correction_mpa == pytest.approx(0.08, abs=0.0061)
    assert stages[0].to_dict()["sensor_zero"]["correction_mpa"] == z.correction_mpa
    prov = provenance_of(None, 1000.0, source="virtual bench", sha256="0" * 64)
    text = models_toml(model_file_from_results(stages, prov))
    assert "[pressurize.sensor_zero]" in text
    assert parse_models(text, "m.toml").stages["pressurize"].sensor_zero == z
    bad = text.replace(f"zero_mpa = {z.zero_mpa!r}", "zero_mpa = 0.5")
    assert bad != text
    with pytest.raises(ValueError, match="zero_mpa"):
        parse_models(bad, "m.toml")
    with pytest.raises(ValueError, match="samples"):
        parse_models(text.replace(f"samples = {z.samples}", "samples = 1"), "m.toml")
    # a noise that would widen eq 40's floor past what a working sensor gives
    with pytest.raises(ValueError, match="noise_mpa"):
        parse_models(text.replace(f"noise_mpa = {z.noise_mpa!r}", "noise_mpa = 4.0"), "m.toml")
    # a file written before step_mpa: the step is 0, the same zero
    old = "\n".join(ln for ln in text.splitlines() if not ln.startswith("step_mpa"))
    assert parse_models(old, "m.toml").stages["pressurize"].sensor_zero == replace(z, step_mpa=0.0)


def test_an_offset_sensor_no_longer_opens_the_valve_at_rest() -> None:
    # a sensor reading 0.08 MPa at rest: above eq 40's 0.05 MPa floor at a zero
    # reference, so the GPC opens the valve over and over before the step; with the
    # zero its bench record measured, never before the step
    params = _offset_plant(0.08)
    models = identified_models(params, seed=1)
    assert models.sensor_zero_mpa == pytest.approx(0.08, abs=0.0061)
    # 1 s at a zero reference, then a 5 MPa step
    man = Maneuver("rest-step", np.array([0.0, 1.0, 1.001]), np.array([0.0, 0.0, 5.0]), 2.0,
                   "1 s released, then 5 MPa")
    t_step = man.first_event_s
    runs = {}
    for zero in (0.0, models.sensor_zero_mpa):
        ctrl = gpc_from_models(replace(models, sensor_zero_mpa=zero), dead_zone=True)
        runs[zero] = simulate(man, ctrl, params, seed=3)
    rest = runs[0.0].t < t_step
    switches = {z: int(np.count_nonzero(np.diff((r.valve_pwm[rest] > 0).astype(int)) == 1))
                for z, r in runs.items()}
    assert switches[0.0] >= 2 and switches[models.sensor_zero_mpa] == 0
    # the step itself still reaches the reference
    got = runs[models.sensor_zero_mpa].pressure[runs[0.0].t > t_step + 0.5]
    assert np.all(np.abs(got - 5.0) < 0.05 * 5.0 + 0.05)


@pytest.mark.parametrize("maneuver", ["step", "sine", "pedal-slow-apply"])
def test_the_compiled_twin_subtracts_it_too(maneuver: str) -> None:
    params = _offset_plant(0.08).replace(sensor={"pressure_noise_mpa": 0.03})
    models = identified_models(params, seed=1)
    ctrl = gpc_from_models(models, dead_zone=True)
    assert ctrl.sensor_zero_mpa > 0.0 and ctrl.supervisor.floor_mpa > DEAD_ZONE.floor_mpa
    assert pack_controller(ctrl) is not None
    m = make_maneuver(maneuver)
    py, cc = simulate(m, ctrl, params, seed=5), simulate_compiled(m, ctrl, params, seed=5)
    # the bound of tests/test_compiled_loop.py: the same commands, pressures to 1e-9 MPa
    np.testing.assert_array_equal(py.motor_pwm, cc.motor_pwm)
    np.testing.assert_array_equal(py.valve_pwm, cc.valve_pwm)
    assert np.max(np.abs(py.pressure - cc.pressure)) <= 1e-9


def test_ehb_design_scores_without_the_zero() -> None:
    # the design's surrogate reads the models' pressure with no zero error, so the
    # candidates are scored as on a calibrated sensor: the same choice with and
    # without a zero in the models (a small grid keeps it quick)
    from ehb.control.gpc import GPCSettings
    from ehb.design import design
    from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC

    models = identified_models(PlantParams())
    grid = [MOTOR_GPC, replace(MOTOR_GPC, Np=8), replace(MOTOR_GPC, gamma=10.0)]
    vgrid = [VALVE_GPC, GPCSettings(Np=4, Nu=1, gamma=0.1, observer_pole=0.8)]
    a = design(models, motor_grid=grid, valve_grid=vgrid)
    b = design(replace(models, sensor_zero_mpa=0.08), motor_grid=grid, valve_grid=vgrid)
    assert [c.cost for c in a.ranked] == [c.cost for c in b.ranked]
    assert b.controller().sensor_zero_mpa == 0.08      # the designed one subtracts it


def test_ehb_identify_says_what_the_rest_told_of_the_sensor() -> None:
    # the text a bench engineer reads (ehb.ident.report.describe): the zero and whether
    # the controllers subtract it, or why it is not known
    from ehb.ident.bench import run_bench
    from ehb.ident.identify import identify_pressurize
    from ehb.ident.report import describe

    res = identify_pressurize(run_bench(PlantParams()))
    assert "zero +0.0000 MPa (inside the noise, not subtracted)" in describe(res)
    low = replace(res, sensor_zero=SensorZero(-0.03, 0.03, 300, 0.0061))
    assert "zero -0.0300 MPa (subtracted by the controllers), noise 0.0300" in describe(low)
    blind = replace(res, sensor_zero=SensorZero(0.0, 0.0, 300, 0.0))
    assert "all 300 readings are 0" in describe(blind)
    assert "reference gauge" in describe(blind)
    assert "not measured" in describe(replace(res, sensor_zero=None))
