"""Sensors: noise level, quantisation, offset, range, sample-and-hold, streaming."""

from __future__ import annotations

import numpy as np
import pytest

from ehb.params import PlantParams, SensorParams
from ehb.plant.sensors import PedalAngleSensor, PressureSensor


def test_pressure_noise_and_quantisation(params: PlantParams) -> None:
    s = PressureSensor(params.sensor, 1e-3, np.random.default_rng(3))
    true = np.full(20000, 5.0)
    meas = s.measure(true)
    q = params.sensor.pressure_resolution_mpa
    # every reading lies on the ADC grid
    np.testing.assert_allclose(meas / q, np.round(meas / q), atol=1e-9)
    # noise: sigma^2 + q^2/12 (uniform quantisation error), within 3 %
    expected = np.sqrt(params.sensor.pressure_noise_mpa ** 2 + q ** 2 / 12)
    assert np.std(meas) == pytest.approx(expected, rel=0.03)
    assert np.mean(meas) == pytest.approx(5.0, abs=0.002)


def test_offset_and_clipping() -> None:
    sp = SensorParams(pressure_noise_mpa=0.0, pressure_resolution_mpa=0.0,
                      pressure_offset_mpa=0.1, pressure_range_mpa=10.0)
    s = PressureSensor(sp, 1e-3)
    np.testing.assert_allclose(s.measure(np.array([0.0, 5.0, 12.0])), [0.1, 5.1, 10.0])


def test_slow_sensor_holds_samples() -> None:
    sp = SensorParams(pressure_rate_hz=100.0, pressure_noise_mpa=0.0, pressure_resolution_mpa=0.0)
    s = PressureSensor(sp, 1e-3)
    true = np.arange(30, dtype=float)
    np.testing.assert_allclose(s.measure(true), np.repeat([0.0, 10.0, 20.0], 10))


def test_streamed_samples_equal_bulk_conversion(params: PlantParams) -> None:
    # what a controller reads tick by tick equals the bulk conversion afterwards
    s = PressureSensor(params.sensor, 1e-3, np.random.default_rng(7))
    true = np.linspace(0.0, 8.0, 500)
    streamed = [s.sample(float(true[k]), k) for k in range(0, 500, 10)]
    np.testing.assert_allclose(streamed, s.measure(true)[::10])
    s.reset()
    assert s.sample(float(true[0]), 0) == streamed[0]


def test_pedal_sensor_resolution(params: PlantParams) -> None:
    # docs/model.md §9: raw angle at 100 Hz with about 0.1 mm of travel resolution
    sp = SensorParams(pedal_noise_mm=0.0)
    s = PedalAngleSensor(sp, 1e-3)
    travel = np.linspace(0.0, 18.0, 2000)
    angle = s.measure_travel(travel)
    travel_meas = np.pi * sp.pedal_lever_mm * angle / 180.0     # eq 21
    assert np.max(np.abs(travel_meas - travel)) <= 0.05 + 18.0 / 2000 * 10 + 1e-9
    steps = np.unique(np.round(np.diff(travel_meas), 9))
    assert np.all(np.isin(np.round(steps / 0.1), [0, 1, 2]))
    assert np.all(angle[:10] == angle[0])           # held for 10 ticks at 100 Hz
