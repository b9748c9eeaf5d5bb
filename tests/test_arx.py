"""ARX models and estimators against known parameters and independent libraries."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from ehb.ident import FFRLS, PAPER_EQ17, RLS, ARXModel, arx_regressors, batch_ls, fit_percent


def _eq17_data(n: int = 4000, noise: float = 0.01, seed: int = 0):
    """Data simulated from eq 17 itself, with white equation noise xi(k) (ARX)."""
    rng = np.random.default_rng(seed)
    # PRBS-like input: random levels held 5-40 samples
    u = np.repeat(rng.uniform(0.0, 0.5, n // 10 + 1), 10)[:n]
    xi = noise * rng.standard_normal(n)
    # A y = B u(k-1-d) + xi   ->  y = (B_full u + xi) / A
    y = signal.lfilter(PAPER_EQ17.B_full(), PAPER_EQ17.A(), u) + signal.lfilter([1.0],
                                                                              PAPER_EQ17.A(), xi)
    return u, y


def test_eq17_numbers_from_notes() -> None:
    # eq 17 (docs/model.md §11): poles 0.9761 and 0.8659, static gain 28.34
    np.testing.assert_allclose(PAPER_EQ17.poles(), [0.9761, 0.8659], atol=1e-4)
    assert PAPER_EQ17.static_gain() == pytest.approx(28.34, abs=0.01)
    # "with the 5-sample delay and u = 1 from t = 0, the model passes 8 MPa at 0.26 s"
    y = PAPER_EQ17.step_response(60)
    assert np.argmax(y > 8.0) * 0.01 == pytest.approx(0.26, abs=0.011)


def test_known_parameter_recovery_batch_rls_ffrls() -> None:
    # Known-parameter recovery: eq 17 with noise, theta within 1 % (b within 3 %)
    u, y = _eq17_data()
    Phi, Y = arx_regressors(u, y, 2, 2, 5)
    truth = PAPER_EQ17.theta
    th_ls = batch_ls(Phi, Y)
    rls = RLS(4)                                   # lambda_f = 1, P0 = 1e6, theta0 = 0
    for phi, yk in zip(Phi, Y, strict=True):
        rls.update(phi, yk)
    ffrls = FFRLS(truth * np.array([1.01, 1.01, 0.8, 1.2]))   # from a stale stored model
    for phi, yk in zip(Phi, Y, strict=True):
        ffrls.update(phi, yk)
    for th in (th_ls, rls.theta, ffrls.theta):
        np.testing.assert_allclose(th[:2], truth[:2], rtol=0.01)
        np.testing.assert_allclose(th[2:], truth[2:], rtol=0.03)
    # RLS from P0 = 1e6 reaches the batch solution
    np.testing.assert_allclose(rls.theta, th_ls, rtol=1e-4)


def test_simulate_matches_scipy_dlsim_and_control() -> None:
    m = PAPER_EQ17
    u = np.sin(np.arange(300) * 0.05) + 1.0
    tf = m.to_dlti()
    _, y_ref = signal.dlsim(tf, u)
    np.testing.assert_allclose(m.simulate(u), y_ref[:, 0], rtol=1e-9, atol=1e-9)
    sys = m.to_control()
    assert control.dcgain(sys) == pytest.approx(m.static_gain(), rel=1e-9)
    np.testing.assert_allclose(np.sort(control.poles(sys).real)[-2:], np.sort(m.poles().real))
    back = ARXModel.from_tf(tf.num, tf.den, m.ts_s)
    np.testing.assert_allclose(back.theta, m.theta)
    assert back.delay_samples == m.delay_samples


def test_one_step_prediction_is_exact_without_noise() -> None:
    u, y = _eq17_data(noise=0.0)
    np.testing.assert_allclose(PAPER_EQ17.predict(u, y), y, atol=1e-9)


def test_fit_percent_by_hand() -> None:
    y = np.array([0.0, 1.0, 2.0, 3.0])
    yhat = np.array([0.0, 1.0, 2.0, 2.0])
    # ||y - yhat|| = 1, ||y - mean|| = sqrt(5)
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.95, 1.0), st.integers(0, 2**31 - 1), st.sampled_from(["rich", "poor", "zero"]))
def test_rls_covariance_stays_symmetric_positive_definite(lam: float, seed: int,
                                                          kind: str) -> None:
    rng = np.random.default_rng(seed)
    est = RLS(4, lambda_f=lam)
    for _ in range(300):
        if kind == "rich":
            phi = rng.standard_normal(4) * 10.0 ** rng.uniform(-3, 3)
        elif kind == "poor":
            phi = np.array([1.0, 1.0, 0.5, 0.5]) * (1 + 1e-9 * rng.standard_normal())
        else:
            phi = np.zeros(4)                      # no excitation at all
        est.update(phi, float(rng.standard_normal()))
        assert np.array_equal(est.P, est.P.T)
        assert np.linalg.eigvalsh(est.P).min() > 0.0
        assert np.trace(est.P) <= est.trace_max * (1 + 1e-12)
        assert np.all(np.isfinite(est.theta))


def test_rls_skips_non_finite_data() -> None:
    est = RLS(2)
    est.update(np.array([1.0, 0.0]), 2.0)
    theta = est.theta.copy()
    est.update(np.array([np.nan, 1.0]), 1.0)
    est.update(np.array([1.0, 1.0]), np.inf)
    assert est.skipped == 2
    np.testing.assert_array_equal(est.theta, theta)
