"""The sealed plant: its trace, its array layouts, the plug-in contract, the bench on it."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from ehb.ident.bench import BenchSettings, run_bench
from ehb.params import PlantParams
from ehb.plant import (
    Plant,
    PlantLike,
    PlantReading,
    PlantTrace,
    SensedPlant,
    as_reading,
)
from ehb.plant.layout import N_O, N_P, N_S, Output, Param, State
from ehb.plant.model import pack_params
from ehb.plant.sensors import PressureSensor

SRC = Path(__file__).resolve().parents[1] / "src" / "ehb"

#: (motor, valve, ticks): rise, hold, release
PROFILE = [(1.0, 0.0, 120), (0.0, 0.0, 40), (0.0, 0.5, 140)]


def test_nothing_outside_the_plant_package_reads_its_arrays() -> None:
    # the kernel and its slot layout are internal: others go through Plant,
    # PlantTrace and the contract
    internal = {"ehb.plant.kernel", "ehb.plant.layout"}
    offenders = []
    for path in SRC.rglob("*.py"):
        if path.parent.name == "plant":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            else:
                continue
            offenders += [f"{path.relative_to(SRC)}:{node.lineno}" for n in names if n in internal]
    assert offenders == []


def test_layout_counts_its_slots_and_packing_fills_every_one(params: PlantParams) -> None:
    assert (N_P, N_S, N_O) == (len(Param), len(State), len(Output))
    assert [int(s) for s in Param] == list(range(N_P))
    P = pack_params(params)
    assert P.shape == (N_P,)
    # hand: a few slots from their formulas
    assert P[Param.CW] == params.wheel.volume_m3 / params.wheel.bulk_modulus_pa
    assert P[Param.NSUB] == params.solver.substeps
    assert P[Param.NPERIOD] == round(1.0 / params.valve.pwm_frequency_hz / params.substep_s)


def test_trace_reads_out_in_library_units(params: PlantParams) -> None:
    plant = Plant(params)
    trace = PlantTrace(301)
    plant.reset(1.5)
    plant.write_state(trace, 0)
    plant.advance_into(1.0, 0.0, 300, trace, 1)
    assert len(trace) == 301
    assert trace.pressure_mpa[0] == 1.5 and trace.motor_current_a[0] == 0.0
    assert trace.pressure_mpa[-1] == pytest.approx(plant.pressure_mpa, abs=0.0)
    # the same ticks as a frozen chunk from a fresh run
    plant.reset(1.5)
    chunk = plant.advance(1.0, 0.0, 300)
    np.testing.assert_array_equal(trace.chunk().pressure_mpa[1:], chunk.pressure_mpa)
    np.testing.assert_array_equal(trace.pump_flow_cm3_s[1:], chunk.pump_flow_cm3_s)
    # 1 A at 12 V: a mean power V*I per tick, motor current positive while driving
    assert np.all(trace.motor_current_a[1:] > 0.0)
    with pytest.raises(ValueError, match="do not fit"):
        plant.advance_into(1.0, 0.0, 2, trace, 300)


def test_as_reading() -> None:
    assert as_reading(2.5) == PlantReading(2.5)
    assert math.isnan(as_reading(2.5).pressure_true_mpa)
    r = PlantReading(1.0, 1.1, 3.0)
    assert as_reading(r) is r


def _run(plant: SensedPlant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = [plant.step(um, uv) for um, uv, n in PROFILE for _ in range(n)]
    meas, true, cur, supply, drive = (np.array(c) for c in zip(*rows, strict=True))
    assert np.all(supply == plant.params.motor.supply_voltage_v)   # the supply it runs on
    # valve 6's driver: off where the valve is commanded off (a zero command switches off
    # at once), on for a share of the tick in [0, 1] where commanded
    uv = np.array([uv for _, uv, n in PROFILE for _ in range(n)])
    assert np.all(drive[uv == 0.0] == 0.0) and np.all((drive >= 0.0) & (drive <= 1.0))
    return meas, true, cur


def test_sensed_plant_meets_the_contract_and_reads_like_the_bulk_sensor(
        params: PlantParams) -> None:
    sp = SensedPlant(params, seed=7)
    assert isinstance(sp, PlantLike) and sp.dt_s == params.solver.plant_dt_s
    meas, true, cur = _run(sp)
    assert sp.k == sum(n for _, _, n in PROFILE)
    # reading of tick k = the sensor's bulk conversion of the true run at k
    sensor = PressureSensor(params.sensor, sp.dt_s, np.random.default_rng(7))
    np.testing.assert_array_equal(meas, sensor.measure(np.concatenate([[0.0], true]))[1:])
    # true pressure and current are the plant's own
    plant = Plant(params)
    np.testing.assert_array_equal(true, np.concatenate(
        [plant.advance(um, uv, n).pressure_mpa for um, uv, n in PROFILE]))
    # driven, then braked by the half-bridge (negative), at rest by the release
    assert np.all(cur[:120] > 0.0) and cur[121] < 0.0 and cur[-1] == 0.0
    # reset restarts the tick count and the noise
    sp.reset()
    assert sp.k == 0
    again = _run(sp)
    np.testing.assert_array_equal(again[0], meas)


def test_sensed_plant_with_a_slow_sensor_holds_from_the_start() -> None:
    p = PlantParams().replace(sensor={"pressure_rate_hz": 100.0})
    sp = SensedPlant(p, seed=5)
    sp.reset(3.0)
    # ticks 1-9 hold the sample of tick 0, taken at the reset pressure
    tick0 = PressureSensor(p.sensor, sp.dt_s, np.random.default_rng(5)).sample(3.0, 0)
    assert [sp.step(0.0, 0.0).pressure_mpa for _ in range(9)] == [tick0] * 9
    assert abs(tick0 - 3.0) < 0.1


def test_bench_on_a_plug_in_plant_runs_the_same_plan() -> None:
    # with a perfect sensor the reading is the true pressure, so the plug-in
    # path decides as the library path does and records the same
    p = PlantParams().replace(sensor={"pressure_noise_mpa": 0.0, "pressure_resolution_mpa": 0.0})
    s = BenchSettings(motor_levels=(0.4, 1.0), valve_levels=(0.2, 1.0), prbs_runs=1)
    lib = run_bench(p, s)
    plug = run_bench(settings=s, plant=SensedPlant(p, seed=s.seed))
    for name in ("t", "motor_pwm", "valve_pwm", "pressure"):
        np.testing.assert_array_equal(getattr(plug, name), getattr(lib, name), err_msg=name)


def test_bench_on_a_noisy_plug_in_plant_records_its_readings() -> None:
    class Counting(SensedPlant):
        ticks = 0

        def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
            Counting.ticks += 1
            return super().step(motor_pwm, valve_pwm)

    s = BenchSettings(motor_levels=(1.0,), valve_levels=(1.0,), prbs_runs=0)
    ds = run_bench(settings=s, plant=Counting(seed=3))
    assert ds.pressure.size == Counting.ticks + 1 and ds.pressure[0] == 0.0
    assert ds.pressure.max() > s.release_from_mpa        # the motor ran until the reading said so
