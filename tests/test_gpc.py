"""GPC: the textbook example, the predictor, the QP solvers against daqp, constraints."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehb.control.gpc import GPC, GPCSettings, diophantine, predictor
from ehb.control.qp import QP, box2, solve_active_set, solve_box
from ehb.ident import PAPER_EQ17, ARXModel

#: Camacho and Bordons, Model Predictive Control, the first-order GPC example:
#: (1 - 0.8 z^-1) y(t) = (0.4 + 0.6 z^-1) u(t-1), N1 = 1, N2 = Nu = 3, lambda = 0.8
CB_MODEL = ARXModel(np.array([-0.8]), np.array([0.4, 0.6]), 0, 1.0)
CB_STEP = np.array([[0.4, 0.0, 0.0], [1.32, 0.4, 0.0], [2.056, 1.32, 0.4]])
#: its free-response terms: y(t), y(t-1) and Du(t-1) coefficients (same example)
CB_G = np.array([[1.8, -0.8], [2.44, -1.44], [2.952, -1.952]])
CB_F2 = np.array([[0.6], [1.08], [1.464]])


def test_camacho_bordons_matrices() -> None:
    pred = predictor(CB_MODEL, Np=3, Nu=3, N1=1)
    np.testing.assert_allclose(pred.F1, CB_STEP, atol=1e-12)
    np.testing.assert_allclose(pred.G, CB_G, atol=1e-12)
    np.testing.assert_allclose(pred.F2, CB_F2, atol=1e-12)


def test_camacho_bordons_gain_by_hand() -> None:
    # unconstrained law DU = (G'G + lambda I)^-1 G' (w - f), computed by hand here
    lam = 0.8
    K = np.linalg.solve(CB_STEP.T @ CB_STEP + lam * np.eye(3), CB_STEP.T)
    gpc = GPC(CB_MODEL, GPCSettings(Np=3, Nu=3, gamma=lam))
    # one step from rest at y = 0 with w = 0.1 (small: the constraints stay inactive);
    # from rest the free response is zero, so DU = K w
    u = gpc.step(0.0, 0.1, 0.0)
    du_hand = K @ np.full(3, 0.1)
    assert u == pytest.approx(du_hand[0], abs=1e-12)


def test_diophantine_identity() -> None:
    # 1 = Atilde E_j + z^-j G_j, checked by multiplying out
    at = np.convolve(PAPER_EQ17.A(), [1.0, -1.0])
    E, G = diophantine(at, 15)
    for j, (e, g) in enumerate(zip(E, G, strict=True), start=1):
        lhs = np.convolve(at, e)
        lhs[j:j + g.size] += g
        expect = np.zeros(lhs.size)
        expect[0] = 1.0
        np.testing.assert_allclose(lhs, expect, atol=1e-9)


def _simulate_arx(model: ARXModel, u: np.ndarray) -> np.ndarray:
    return model.simulate(u)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 0.95), st.floats(0.0, 0.6), st.integers(0, 4), st.integers(1, 12),
       st.sampled_from([0.0, 0.6, 0.85]), st.integers(0, 2**31 - 1))
def test_predictions_equal_the_model(p1: float, p2: float, d: int, Np: int, pole: float,
                                     seed: int) -> None:
    # noise-free, the predictor (with or without T) gives the model's own future
    a = np.convolve([1.0, -p1], [1.0, -p2])[1:]
    model = ARXModel(a, np.array([0.3, 0.2]), d, 0.01)
    gpc = GPC(model, GPCSettings(Np=Np, Nu=1, gamma=0.1, observer_pole=pole))
    rng = np.random.default_rng(seed)
    n = 60
    u = np.zeros(n + gpc.pred.N1 + Np)
    for k in range(n):
        y = _simulate_arx(model, u[:k + 1])[k]
        gpc._observe(y)                               # y(k) seen, u(k) not yet chosen
        if k == n - 1:
            break
        uk = float(rng.uniform(0.0, 1.0))
        du = uk - gpc.u_prev
        duf = du - sum(t * gpc._dup[i] for i, t in enumerate(gpc._t_tail))
        gpc._dup.insert(0, duf)
        gpc._dup.pop()
        gpc.u_prev = uk
        u[k] = uk
    free = gpc.free_response()
    u[n - 1:] = u[n - 2]                              # Du(k) = Du(k+1) = ... = 0
    y_all = _simulate_arx(model, u)
    k = n - 1
    truth = y_all[k + gpc.pred.N1:k + gpc.pred.N1 + Np]
    np.testing.assert_allclose(free, truth, atol=1e-6 * (1 + np.max(np.abs(truth))))


def _random_qp(rng: np.random.Generator, n: int, gpc_like: bool) -> QP:
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    f = rng.standard_normal(n) * 3
    if gpc_like:
        u_prev = float(rng.uniform(0, 1))
        C0 = np.tril(np.ones((n, n)))
        A = np.vstack([-C0, C0])
        b = np.concatenate([np.full(n, u_prev), np.full(n, 1 - u_prev)])
    else:
        m = 2 * n
        A = rng.standard_normal((m, n))
        b = rng.uniform(0.1, 2.0, m)             # x = 0 feasible
    return QP(H, f, A, b)


def _daqp(qp: QP) -> np.ndarray:
    x, _, flag, _ = daqp.solve(qp.H, qp.f, qp.A_ineq, qp.b_ineq,
                               np.full(qp.b_ineq.size, -1e30), np.zeros(qp.b_ineq.size,
                                                                        dtype=np.int32))
    assert flag == 1
    return np.asarray(x)


@pytest.mark.parametrize("gpc_like", [True, False])
def test_active_set_against_daqp(gpc_like: bool) -> None:
    # an independent solver (daqp, a dual active-set method) on 3000 random QPs
    rng = np.random.default_rng(42)
    worst = 0.0
    for _ in range(3000):
        n = int(rng.integers(1, 6))
        qp = _random_qp(rng, n, gpc_like)
        x = solve_active_set(qp).x
        x_ref = _daqp(qp)
        assert qp.max_violation(x) < 1e-9
        worst = max(worst, float(np.max(np.abs(x - x_ref))))
    assert worst < 1e-7


def test_box_closed_form_against_daqp() -> None:
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = int(rng.integers(1, 3))
        M = rng.standard_normal((n, n))
        H = M @ M.T + 0.05 * np.eye(n)
        f = rng.standard_normal(n) * 4
        v = solve_box(H, f)
        A = np.vstack([np.eye(n), -np.eye(n)])
        b = np.concatenate([np.ones(n), np.zeros(n)])
        ref = _daqp(QP(H, f, A, b))
        np.testing.assert_allclose(v, ref, atol=1e-9)
        if n == 2:
            v2 = box2(H[0, 0], H[0, 1], H[1, 1], f[0], f[1])
            np.testing.assert_allclose(v2, ref, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 12.0), st.floats(0.0, 12.0)), min_size=1,
                max_size=50), st.integers(1, 3), st.sampled_from([0.0, 0.8]))
def test_gpc_output_always_within_limits(seq, Nu: int, pole: float) -> None:
    gpc = GPC(PAPER_EQ17, GPCSettings(Np=8, Nu=Nu, gamma=0.05, observer_pole=pole))
    for r, y in seq:
        u = gpc.step(0.0, r, y)
        assert 0.0 <= u <= 1.0


def test_fast_path_equals_the_qp() -> None:
    # the closed form in level coordinates and the active-set QP in DU agree
    rng = np.random.default_rng(3)
    for Nu in (1, 2):
        fast = GPC(PAPER_EQ17, GPCSettings(Np=8, Nu=Nu, gamma=0.3, observer_pole=0.8))
        for _ in range(300):
            r, y = float(rng.uniform(0, 10)), float(rng.uniform(0, 10))
            saved = (list(fast._yp), list(fast._dup), fast.u_prev)
            fast._observe(y)
            du = solve_active_set(fast.qp(r)).x[0]          # the QP as data, in DU
            fast._yp, fast._dup, fast.u_prev = list(saved[0]), list(saved[1]), saved[2]
            u = fast.step(0.0, r, y)                           # the closed form
            assert u == pytest.approx(saved[2] + du, abs=1e-9)


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError, match=r"Nu \(3\) must not exceed Np \(2\)"):
        GPCSettings(Np=2, Nu=3)
    with pytest.raises(ValueError, match="preview"):
        GPC(PAPER_EQ17, GPCSettings(preview=True))
