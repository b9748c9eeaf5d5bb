"""Identification on the built-in plant: the calibration to the paper (eqs 17-18),
the maps, the discretisation and FFRLS drift tracking."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import signal

from ehb.ident import (
    FFRLS,
    PAPER_EQ17,
    PAPER_EQ18_B,
    PAPER_EQ18_DELAY_S,
    PAPER_FIT_PERCENT,
    RLS,
    ARXModel,
    arx_regressors,
    fit_percent,
    identify_depressurize,
    identify_pressurize,
)
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.discretize import pressurize_tf, zoh_arx
from ehb.params import PlantParams
from ehb.plant import Plant
from ehb.plant.nominal import motor_map


@pytest.fixture(scope="module")
def bench() -> object:
    return run_bench(PlantParams(), BenchSettings(seed=0))


@pytest.fixture(scope="module")
def press(bench):
    return identify_pressurize(bench)


def test_pressurising_model_close_to_eq17(press) -> None:
    # Issue 3's calibration targets, against eq 17 (docs/model.md §11), on noisy bench data
    m = press.model
    poles = np.sort(m.poles().real)[::-1]
    assert abs(poles[0] - 0.976) < 0.01
    assert abs(poles[1] - 0.866) < 0.01
    assert m.static_gain() == pytest.approx(PAPER_EQ17.static_gain(), rel=0.10)
    assert m.delay_samples * m.ts_s == pytest.approx(0.05)
    assert press.fit_data == "validation"
    assert press.fit_percent >= PAPER_FIT_PERCENT          # Figure 8: 94.8 %


def test_rls_gives_the_batch_model(bench, press) -> None:
    # eqs 15-16 with lambda_f = 1, P(0) = 1e6 I reach the least-squares solution
    rls = identify_pressurize(bench, delay=press.model.delay_samples, method="rls")
    np.testing.assert_allclose(rls.model.theta, press.model.theta, rtol=1e-3, atol=1e-5)


def test_release_model_close_to_eq18(bench) -> None:
    rel = identify_depressurize(bench)
    assert rel.model.b[0] == pytest.approx(PAPER_EQ18_B, rel=0.15)
    assert abs(rel.model.delay_samples * rel.model.ts_s - PAPER_EQ18_DELAY_S) <= 0.01 + 1e-12
    assert rel.fit_percent > 85.0


def test_delay_search_has_a_clear_minimum(press) -> None:
    e = press.delay_errors
    d = press.model.delay_samples
    assert e[d] < e[0] * 0.8 and e[d] < e[max(e)] * 0.8
    # the cross-correlation of the increments rises first at the dead time (Figure 7)
    r = press.xcorr
    first = int(np.flatnonzero(r > 0.1 * r.max())[0])
    assert abs(first - (d + 1)) <= 1


def test_estimated_motor_map_matches_the_physics(press, bench) -> None:
    # the initial-slope map against the friction-torque map of the plant's own
    # parameters (ehb.plant.nominal.motor_map): within 0.02 of u above the dead zone
    est = press.input_map
    nominal = motor_map(PlantParams())
    v = np.linspace(0.36, 1.0, 30)
    np.testing.assert_allclose(est(v), nominal(v), atol=0.02)
    assert 0.3 <= est.dead_zone_end < 0.36


def test_zoh_against_scipy_and_python_control() -> None:
    num, den = pressurize_tf(PlantParams())
    m = zoh_arx(num, den, 0.01, delay_samples=5)
    ref = control.c2d(control.tf(num, den), 0.01, "zoh")
    np.testing.assert_allclose(m.A(), np.asarray(ref.den[0][0]) / ref.den[0][0][0], rtol=1e-9)
    np.testing.assert_allclose(m.b, np.trim_zeros(np.asarray(ref.num[0][0]), "f")
                               / ref.den[0][0][0], rtol=1e-9)
    numd, dend, _ = signal.cont2discrete((num, den), 0.01, method="zoh")
    assert control.dcgain(ref) == pytest.approx(m.static_gain(), rel=1e-9)
    np.testing.assert_allclose(m.A(), dend, rtol=1e-9)
    assert m.delay_samples == 5


def test_zoh_of_the_physics_is_close_to_the_identified(press) -> None:
    # the reduced physical model of eq 10, discretised, against identification
    num, den = pressurize_tf(PlantParams())
    m = zoh_arx(num, den, 0.01, 5)
    np.testing.assert_allclose(np.sort(m.poles().real), np.sort(press.model.poles().real),
                               atol=0.01)
    assert m.static_gain() == pytest.approx(press.model.static_gain(), rel=0.06)


def _records(betas: np.ndarray, levels: np.ndarray):
    """Motor steps (0.8 s at 10 ms, from rest) at the given bulk moduli and levels."""
    base = PlantParams()
    plant = Plant(base)
    fmap = motor_map(base)
    recs = []
    for lev, beta in zip(levels, betas, strict=True):
        plant.retune(base.replace(wheel={"bulk_modulus_pa": float(beta)}))
        plant.reset()
        y, u = [0.0], []
        for k in range(80):
            v = 0.0 if k < 10 else float(lev)
            y.append(plant.advance(v, 0.0, 10).pressure_mpa[-1])
            u.append(float(fmap(v)))
        recs.append((np.array(u), np.array(y[:-1])))
    return recs


def test_ffrls_tracks_bulk_modulus_drift_rls_does_not() -> None:
    # the bulk modulus falls by 30 % over 200 steps, 160 s (a warming, aerating
    # fluid): slow against FFRLS's memory of about 1/(1 - 0.999) = 1000 samples
    rng = np.random.default_rng(3)
    beta0 = PlantParams().wheel.bulk_modulus_pa
    betas = np.linspace(1.0, 0.7, 200) * beta0
    drift = _records(betas, rng.uniform(0.4, 0.9, betas.size))
    d = 5
    start = identify_pressurize(run_bench(PlantParams(), BenchSettings(seed=1)), delay=d).model
    rls = RLS(4, lambda_f=1.0, theta0=start.theta, P0=1e2)
    ff = FFRLS(start.theta)                                   # lambda_f = 0.999
    for u, y in drift:
        Phi, Y = arx_regressors(u, y, 2, 2, d)
        for phi, yk in zip(Phi, Y, strict=True):
            rls.update(phi, yk)
            ff.update(phi, yk)
    # judged on fresh steps of the plant as it is at the end of the drift
    check = _records(np.full(5, betas[-1]), np.array([0.45, 0.55, 0.65, 0.75, 0.85]))
    y = np.concatenate([yy for _, yy in check])

    def free_run_fit(theta: np.ndarray) -> float:
        m = ARXModel.from_theta(theta, 2, d, 0.01)
        return fit_percent(y, np.concatenate([m.simulate(uu) for uu, _ in check]))

    fit_ff, fit_rls, fit_start = (free_run_fit(th) for th in (ff.theta, rls.theta, start.theta))
    assert fit_ff > 95.0
    # FFRLS's error is less than half of RLS's, which is stuck near the average
    assert 100.0 - fit_ff < 0.5 * (100.0 - fit_rls)
    assert fit_rls < fit_ff < 100.0 and fit_start < fit_rls
