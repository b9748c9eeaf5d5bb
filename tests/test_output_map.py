"""The pressurising stage's Wiener output map (docs/model.md §26).

References: the inverse against ``scipy.optimize.brentq`` (an independent
bracketing root finder) and the slope against a central difference;
identification against a known Hammerstein-Wiener system (an ARX model in
``z`` run by ``scipy.signal.lfilter``, its output taken through ``g^-1``:
known-parameter recovery); the GPC with a map against the GPC without one fed
``g`` of the same signals (the map's definition); the compiled twins against
the Python objects; the model file's round trip.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import lfilter

from ehb.control.compiled import pack_controller
from ehb.control.gpc import GPC, GPCSettings
from ehb.design.surrogate import ModelPlant, SurrogateArrays, run_surrogate
from ehb.ident.data import Dataset
from ehb.ident.identify import OUTPUT_MAP_GRID, identify_pressurize
from ehb.ident.modelfile import (
    ModelFileError,
    StageModel,
    model_file_from_results,
    models_toml,
    parse_models,
)
from ehb.lti import ARXModel
from ehb.maps import OutputMap, output_slope, output_y, output_z
from ehb.params import PlantParams
from ehb.sim import make_maneuver, simulate
from ehb.sim.compiled import simulate_compiled
from ehb.sim.controllers import PlantModels, gpc_from_models
from ehb.sim.model_file import plant_models

#: a known Wiener system: A = (1 - 0.97 z^-1)(1 - 0.85 z^-1), b = [0.02, 0.015], d = 3
TRUE_A = np.convolve([1.0, -0.97], [1.0, -0.85])
TRUE_B = np.array([0.02, 0.015])
TRUE_D = 3
TRUE_MAP = OutputMap(1.0, 1.0)          # a point of OUTPUT_MAP_GRID


# ----------------------------------------------------------------- the map itself

@pytest.mark.parametrize("a, psi", [(0.5, 0.5), (1.0, 1.0), (4.0, 2.0), (8.0, 0.3)])
def test_inverse_is_the_root_brentq_finds(a: float, psi: float) -> None:
    g = OutputMap(a, psi)
    for z in (1e-6, 0.01, 0.3, 1.0, 2.5, 7.0, 16.0, 40.0):
        ref = brentq(lambda y, z=z: g.scalar(y) - z, 0.0, z, xtol=1e-15, rtol=1e-15)
        assert output_y(a, psi, z) == pytest.approx(ref, rel=1e-12, abs=1e-14)
        assert float(g.inverse(np.array([z]))[0]) == pytest.approx(ref, rel=1e-12, abs=1e-14)
    y = np.linspace(-2.0, 20.0, 1001)
    np.testing.assert_allclose(g.inverse(g(y)), y, atol=1e-12)


def test_slope_is_the_derivative_and_the_map_is_the_stated_formula() -> None:
    g = OutputMap(2.0, 0.7)
    y = np.linspace(0.05, 15.0, 300)
    h = 1e-6
    np.testing.assert_allclose(g.slope(y), (g(y + h) - g(y - h)) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(g(y), y + 2.0 * 0.7 * (1.0 - np.exp(-y / 0.7)), rtol=1e-15)
    # scalar twins give the array values; below zero the tangent at zero
    for v in (-0.5, 0.0, 0.3, 4.0):
        assert output_z(2.0, 0.7, v) == float(g(np.array([v]))[0])
        assert output_slope(2.0, 0.7, v) == pytest.approx(float(g.slope(np.array([v]))[0]))
    assert g.scalar(-0.5) == pytest.approx(-1.5)


def test_identity_and_bad_parameters() -> None:
    assert OutputMap().identity
    y = np.array([0.0, 1.0, 9.0])
    np.testing.assert_array_equal(OutputMap()(y), y)
    with pytest.raises(ValueError, match="a must be a finite number >= 0"):
        OutputMap(-1.0, 1.0)
    with pytest.raises(ValueError, match="psi_mpa must be a finite number > 0"):
        OutputMap(1.0, 0.0)


# ----------------------------------------------------------------- identification

def _wiener_record(g: OutputMap) -> Dataset:
    """Steps from rest to nine levels at 10 ms, each record closed by a full valve release."""
    u_parts, v_parts, y_parts = [], [], []
    for level in np.linspace(0.2, 1.0, 9):
        u = np.concatenate([np.zeros(30), np.full(100, level)])
        z = lfilter(np.concatenate([np.zeros(1 + TRUE_D), TRUE_B]), TRUE_A, u)
        u_parts += [u, np.zeros(20)]
        v_parts += [np.zeros(u.size), np.ones(20)]
        y_parts += [g.inverse(z), np.zeros(20)]
    u, v, y = (np.concatenate(x) for x in (u_parts, v_parts, y_parts))
    return Dataset(np.arange(u.size) * 0.01, u, v, y, "known Wiener system")


def test_identification_recovers_a_known_wiener_system() -> None:
    assert (TRUE_MAP.a, TRUE_MAP.psi_mpa) in OUTPUT_MAP_GRID
    res = identify_pressurize(_wiener_record(TRUE_MAP), linear_input=True)
    assert res.output_map == TRUE_MAP
    assert res.model.delay_samples == TRUE_D
    np.testing.assert_allclose(res.model.A(), TRUE_A, atol=1e-8)
    np.testing.assert_allclose(res.model.b, TRUE_B, atol=1e-9)
    assert res.fit_percent == pytest.approx(100.0, abs=1e-5)
    assert res.fit_percent_linear is not None and res.fit_percent_linear < 99.0
    # without the search: the linear stage, as the paper fits it
    lin = identify_pressurize(_wiener_record(TRUE_MAP), linear_input=True, output_map=False)
    assert lin.output_map is None and lin.fit_percent == pytest.approx(res.fit_percent_linear)
    # the stage's own simulate goes through the map: the record comes back
    u, y = res.records[res.validation[0]]
    np.testing.assert_allclose(res.simulate(u), y, atol=1e-8)


def test_a_linear_system_keeps_the_linear_stage() -> None:
    """No map when the plant is linear in the pressure (the default plant: the paper's
    stage, so the named controllers and reproduce's numbers do not change)."""
    res = identify_pressurize(_wiener_record(OutputMap()), linear_input=True)
    assert res.output_map is None and res.fit_percent_linear is None


# ----------------------------------------------------------------- the controller

def _z_model() -> ARXModel:
    return ARXModel(TRUE_A[1:], TRUE_B, TRUE_D, 0.01)


@pytest.mark.parametrize("rate", [0.0, 12.0])
def test_gpc_with_a_map_is_the_gpc_on_mapped_signals(rate: float) -> None:
    """GPC(model, output_map=g).step(r, y) == GPC(model).step(g(r), g(y)), and a predicted
    ramp's rate enters as dz/dt = g'(r) dr/dt."""
    g = OutputMap(2.0, 0.8)
    s = GPCSettings(Np=12, Nu=2, gamma=0.05, observer_pole=0.8, hold_start=True)
    with_map, plain = GPC(_z_model(), s, output_map=g), GPC(_z_model(), s)
    rng = np.random.default_rng(3)
    for k in range(200):
        r = 4.0 + 2.0 * math.sin(0.05 * k)
        y = max(0.0, r - 0.5 + 0.1 * rng.standard_normal())
        with_map.reference_rate = rate
        plain.reference_rate = rate * g.slope_scalar(r)
        assert with_map.step(0.01 * k, r, y) == plain.step(0.01 * k, g.scalar(r), g.scalar(y))
    with pytest.raises(ValueError, match="linear"):
        GPC(_z_model(), s, output="log", output_map=g)


@pytest.fixture(scope="module")
def mapped_models() -> PlantModels:
    """The default plant's identified models with an output map put on the motor stage."""
    from ehb.sim.controllers import identified_models

    return replace(identified_models(PlantParams()), motor_output_map=OutputMap(1.0, 0.5))


@pytest.mark.parametrize("maneuver", ["step", "staircase", "sine", "pedal-fast-apply"])
def test_compiled_loop_equals_python_loop_with_a_map(maneuver: str, mapped_models) -> None:
    from ehb.control.prediction import PredictionSettings

    params = PlantParams()
    for ctrl in (gpc_from_models(mapped_models, dead_zone=True),
                 gpc_from_models(mapped_models, dead_zone=True,
                                 prediction=PredictionSettings())):
        m = make_maneuver(maneuver)
        a, b = simulate(m, ctrl, params, seed=5), simulate_compiled(m, ctrl, params, seed=5)
        assert np.array_equal(a.motor_pwm, b.motor_pwm)
        assert np.array_equal(a.valve_pwm, b.valve_pwm)
        assert np.max(np.abs(a.pressure - b.pressure)) <= 1e-9


def test_surrogate_with_a_map_is_the_model_plant_under_simulate(mapped_models) -> None:
    ctrl = gpc_from_models(mapped_models, dead_zone=True)
    cc, sa = pack_controller(ctrl), SurrogateArrays.of(mapped_models)
    assert (sa.wa, sa.wpsi) == (1.0, 0.5)
    for name in ("step", "sine"):
        maneuver = make_maneuver(name)
        r = simulate(maneuver, ctrl, PlantParams(), plant=ModelPlant(mapped_models, seed=5))
        n = r.t.size - 1
        w = np.random.default_rng(5).standard_normal(n)
        s = run_surrogate(cc, sa, r.pressure_ref[:n], maneuver.initial_pressure_mpa, w)
        assert np.array_equal(s.motor_pwm, r.motor_pwm[:n]), name
        np.testing.assert_allclose(s.y, r.pressure[:n], atol=1e-12)


def test_model_plant_pump_is_the_arx_model_in_z(mapped_models) -> None:
    """From rest at a constant input the ModelPlant's pressure is g^-1 of lfilter's z."""
    plant = ModelPlant(mapped_models, noise_mpa=0.0, resolution_mpa=0.0)
    m, g = mapped_models.motor_model, mapped_models.motor_output_map
    u = float(mapped_models.motor_map(0.7))
    y = [plant.step(0.7, 0.0).pressure_true_mpa for _ in range(150)]
    z = lfilter(m.B_full(), m.A(), np.full(151, u))
    np.testing.assert_allclose(y, g.inverse(z[1:]), atol=1e-10)


# ----------------------------------------------------------------- the model file

def test_model_file_round_trip_with_a_map() -> None:
    res = identify_pressurize(_wiener_record(TRUE_MAP), linear_input=True)
    from ehb.ident.modelfile import Provenance

    prov = Provenance("known Wiener system", "0" * 64, 100.0, "2026-12-14T00:00:00Z", "test")
    text = models_toml(model_file_from_results([res], prov))
    assert "[pressurize.output_map]" in text
    back, want = parse_models(text).stages["pressurize"], StageModel.from_result(res)
    assert (back.output_map, back.fit_percent_linear) == (want.output_map,
                                                          want.fit_percent_linear)
    np.testing.assert_array_equal(back.model.a, want.model.a)       # every bit
    np.testing.assert_array_equal(back.model.b, want.model.b)
    bad = text.replace("psi_mpa = 1.0", "psi_mpa = -1.0")
    with pytest.raises(ModelFileError, match="output_map"):
        parse_models(bad)


def test_model_file_carries_the_map_to_the_controllers(tmp_path) -> None:
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize
    from ehb.ident.modelfile import provenance_of
    from ehb.plant.family import variant

    # design variant 2 of `wide` (soft P-V curve): its record takes a map
    params = variant("wide", 2, split="design").params
    ds = run_bench(params, BenchSettings(seed=2))
    press, rel = identify_pressurize(ds), identify_depressurize(ds)
    assert press.output_map is not None and press.fit_percent > press.fit_percent_linear
    prov = provenance_of(None, 1000.0, source="bench", sha256="a" * 64)
    models = plant_models(parse_models(models_toml(model_file_from_results([press, rel],
                                                                          prov))))
    assert models.motor_output_map == press.output_map
    assert gpc_from_models(models, dead_zone=True).motor.output_map == press.output_map
