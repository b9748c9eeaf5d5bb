"""The physical fit (``ehb.ident.physical``): replay, known-parameter recovery, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.data import Dataset
from ehb.ident.physical import (
    NAMES,
    PhysicalFitSettings,
    fit_physical,
    params_of,
    replay,
    start_values,
)
from ehb.params import PlantParams
from ehb.plant.family import variant

#: a short plan: three motor levels, three valve levels, one PRBS run (about 17 s)
SHORT = BenchSettings(motor_levels=(0.4, 0.7, 1.0), valve_levels=(0.1, 0.3, 0.6),
                      prbs_runs=1, seed=3)


def _values(**changed: float) -> dict[str, float]:
    v = start_values()
    v.update(changed)
    return v


def test_params_of_the_start_values_is_the_default_car() -> None:
    # the start values with the default delays and the linear P-V law are the calibrated
    # car (the family's laws give back the base set at 20 deg C and scales 1)
    p = params_of(_values())
    assert p.motor == PlantParams().motor and p.valve == PlantParams().valve
    assert p.wheel.bulk_modulus_pa == pytest.approx(PlantParams().wheel.bulk_modulus_pa)
    assert p.sensor.pressure_noise_mpa == 0.0


def test_replay_is_the_bench_run_of_the_same_plant() -> None:
    # exact reference: a noise-free sensor on the same plant reads what the replay
    # computes, to the sensor's quantisation step
    p = PlantParams().replace(sensor={"pressure_noise_mpa": 0.0})
    ds = run_bench(p, SHORT)
    y = replay(p, ds)
    step = p.sensor.pressure_resolution_mpa
    assert np.max(np.abs(np.maximum(y, 0.0) - ds.pressure)) <= step / 2 + 1e-9
    assert y.max() > 5.0


def test_replay_runs_the_same_compiled_and_as_plain_python(monkeypatch) -> None:
    # the replay runs the record's steps through the bench's compiled plan runner;
    # its readable twin (one Plant.advance_into a step) gives the same pressures to the bit
    import ehb.ident.bench as bench

    p = PlantParams()
    ds = run_bench(p, SHORT)
    fast = replay(p, ds)
    monkeypatch.setattr(bench, "_run_plan_jit", None)
    assert np.array_equal(replay(p, ds), fast)


def test_known_parameters_are_recovered() -> None:
    # known-parameter recovery: a record of a unit with a weaker motor, a more turbulent
    # orifice and a sensor reading 0.05 MPa high; the fit starts at the calibrated car
    truth = _values(motor_resistance_scale=1.25, orifice_exponent=0.7,
                    sensor_offset_mpa=0.05)
    p = params_of(truth).replace(sensor={"pressure_noise_mpa": 0.01})
    ds = run_bench(p, SHORT)
    names = ("motor_resistance_scale", "orifice_exponent", "sensor_offset_mpa",
             "tube_delay_s", "gap_delay_s")
    fit = fit_physical(ds, names=names, settings=PhysicalFitSettings(pv_laws=(0,),
                                                                     max_nfev=30))
    assert fit.values["motor_resistance_scale"] == pytest.approx(1.25, rel=0.05)
    assert fit.values["orifice_exponent"] == pytest.approx(0.7, abs=0.03)
    assert fit.values["sensor_offset_mpa"] == pytest.approx(0.05, abs=0.01)
    assert fit.values["tube_delay_s"] + fit.values["gap_delay_s"] == pytest.approx(0.048,
                                                                                 abs=0.004)
    # the replay is as close as the sensor's noise allows
    assert fit.rms_mpa < 0.02
    assert fit.params.sensor.pressure_offset_mpa == fit.values["sensor_offset_mpa"]


@pytest.mark.slow
def test_the_soft_law_is_chosen_for_a_soft_caliper() -> None:
    # a family variant whose caliper is soft at low pressure: of the two P-V laws the
    # soft one replays its record closer (the structure choice of the module notes)
    v = next(v for v in (variant("wide", i) for i in range(10)) if v.draws["pv_nonlinear"])
    ds = run_bench(v.params, SHORT)
    fit = fit_physical(ds)
    assert fit.values["pv_nonlinear"] == 1.0
    assert fit.rms_by_law[1] < 0.5 * fit.rms_by_law[0]
    assert fit.rms_mpa < 3 * v.draws["sensor_noise_mpa"] + 0.02


def test_start_values_give_back_any_base() -> None:
    # what is not fitted keeps the base set's value: a 24 V unit with a turbulent orifice
    # and a sensor 0.1 MPa high comes back as it is from the start values
    base = PlantParams().replace(motor={"supply_voltage_v": 24.0}, valve={"exponent": 0.5},
                                 sensor={"pressure_offset_mpa": 0.1})
    p = params_of(start_values(base), base)
    assert p.motor.supply_voltage_v == 24.0 and p.valve == base.valve
    assert p.sensor.pressure_offset_mpa == 0.1
    assert p.line.tube_delay_s == base.line.tube_delay_s


def test_bad_records_are_refused_with_the_reason() -> None:
    ds = run_bench(PlantParams(), SHORT)
    short = Dataset(ds.t[:500], ds.motor_pwm[:500], ds.valve_pwm[:500], ds.pressure[:500])
    with pytest.raises(ValueError, match="lasts 0.499 s"):
        fit_physical(short)
    # 500 Hz: the replay cannot run between its samples, and the message says the rate
    coarse = Dataset(ds.t[::2], ds.motor_pwm[::2], ds.valve_pwm[::2], ds.pressure[::2])
    with pytest.raises(ValueError, match="sampled at 500 Hz"):
        fit_physical(coarse)
    # timestamps with 1 us of jitter are a 1 kHz record (the replay counts samples)
    rng = np.random.default_rng(0)
    jitter = Dataset(ds.t + rng.uniform(-1e-6, 1e-6, ds.t.size), ds.motor_pwm, ds.valve_pwm,
                     ds.pressure)
    names = ("sensor_offset_mpa",)
    one = PhysicalFitSettings(pv_laws=(0,), max_nfev=2)
    assert fit_physical(jitter, names=names, settings=one).values == \
        fit_physical(ds, names=names, settings=one).values
    motor_only = Dataset(ds.t, ds.motor_pwm, np.zeros_like(ds.valve_pwm), ds.pressure)
    with pytest.raises(ValueError, match="both the motor and valve 6"):
        fit_physical(motor_only)
    with pytest.raises(ValueError, match="unknown physical parameter"):
        fit_physical(ds, names=("motor_resistance",))
    with pytest.raises(ValueError, match="pv_laws"):
        PhysicalFitSettings(pv_laws=(2,))
    assert set(NAMES) >= {"tube_delay_s", "gap_delay_s", "sensor_offset_mpa"}


def test_a_cold_unit_is_found_from_the_cold_retry() -> None:
    # known-parameter recovery on `wide` design variant 18 (fluid at -28.2 C), its
    # benchmark record (the paper's plan and the coast runs): from the 20 C start the
    # fit stops at 21.9 C, 0.062 MPa RMS (the slow flows taken up by the motor's and the
    # valve's parameters); the retry from -15 C finds the temperature and replays the
    # record at its sensor's noise (0.010 MPa)
    from ehb.ident.bench import COAST_RUNS

    v = variant("wide", 18, split="design")
    fit = fit_physical(run_bench(v.params, BenchSettings(seed=18, **COAST_RUNS)))
    assert abs(fit.values["temperature_c"] - v.draws["temperature_c"]) < 3.0
    assert fit.rms_mpa < 2.0 * v.draws["sensor_noise_mpa"]
