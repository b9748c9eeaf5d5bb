"""The GPC's quadratic programme as data, and our exact solvers for it (eqs 35-37).

    minimise   1/2 x' H x + f' x     subject to   A_ineq x <= b_ineq

``solve_active_set`` is a primal active-set method (Nocedal and Wright,
Algorithm 16.3) for a strictly convex QP from a feasible start; it is exact up
to rounding and ends in finitely many steps. ``solve_box`` solves the box
``0 <= v <= 1`` form that the GPC's input constraints take in level
coordinates, in closed form for one or two variables (the optimum is the
unconstrained one, or the best of the edge minimisers). Both are small enough
to read; a test checks them against daqp on thousands of random problems.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehb.jit import jitable, pmax, pmin


@dataclass(frozen=True)
class QP:
    """``min 1/2 x'Hx + f'x  s.t.  A_ineq x <= b_ineq``; all plain arrays."""

    H: np.ndarray
    f: np.ndarray
    A_ineq: np.ndarray
    b_ineq: np.ndarray

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.H @ x + self.f @ x)

    def max_violation(self, x: np.ndarray) -> float:
        return float(np.max(self.A_ineq @ x - self.b_ineq, initial=0.0))


@dataclass(frozen=True)
class QPResult:
    x: np.ndarray
    active: tuple[int, ...]
    iterations: int


def solve_active_set(qp: QP, x0: np.ndarray | None = None, tol: float = 1e-12,
                     max_iter: int = 100) -> QPResult:
    """Primal active-set solution of a strictly convex QP.

    ``x0`` must be feasible (default: zeros, feasible when ``b_ineq >= 0``).
    """
    H, f, A, b = qp.H, qp.f, qp.A_ineq, qp.b_ineq
    n = H.shape[0]
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    if np.any(A @ x - b > 1e-9 * (1.0 + np.abs(b))):
        raise ValueError("the start point is infeasible; pass a feasible x0")
    W: list[int] = []
    for it in range(1, max_iter + 1):
        g = H @ x + f
        # equality-constrained step: min 1/2 p'Hp + g'p  s.t.  A_W p = 0   (KKT system)
        m = len(W)
        K = np.zeros((n + m, n + m))
        K[:n, :n] = H
        if m:
            K[:n, n:] = A[W].T
            K[n:, :n] = A[W]
        sol = np.linalg.solve(K, np.concatenate([-g, np.zeros(m)]))
        p, lam = sol[:n], sol[n:]
        if np.max(np.abs(p), initial=0.0) <= tol * (1.0 + np.max(np.abs(x), initial=0.0)):
            # multipliers of A_W x <= b_W must be >= 0 at the optimum
            if m == 0 or np.min(lam) >= -tol:
                return QPResult(x, tuple(sorted(W)), it)
            W.pop(int(np.argmin(lam)))
            continue
        # step length: the first constraint outside W that the step would cross
        alpha, block = 1.0, -1
        Ap = A @ p
        for i in range(A.shape[0]):
            if i in W or Ap[i] <= tol:
                continue
            step = (b[i] - A[i] @ x) / Ap[i]
            if step < alpha:
                alpha, block = max(step, 0.0), i
        x = x + alpha * p
        if block >= 0:
            W.append(block)
    raise RuntimeError(f"active-set QP did not converge in {max_iter} iterations")


def _box1(h: float, g: float) -> float:
    return min(max(-g / h, 0.0), 1.0)


def solve_box(Hv: np.ndarray, fv: np.ndarray) -> np.ndarray:
    """``min 1/2 v'Hv v + fv'v`` over the box ``0 <= v <= 1``, closed form for n <= 2.

    For larger n it falls back to :func:`solve_active_set`.
    """
    n = fv.shape[0]
    if n == 1:
        return np.array([_box1(float(Hv[0, 0]), float(fv[0]))])
    if n == 2:
        h11, h12, h22 = float(Hv[0, 0]), float(Hv[0, 1]), float(Hv[1, 1])
        g1, g2 = float(fv[0]), float(fv[1])
        v1, v2 = box2(h11, h12, h22, g1, g2)
        return np.array([v1, v2])
    A = np.vstack([np.eye(n), -np.eye(n)])
    b = np.concatenate([np.ones(n), np.zeros(n)])
    return solve_active_set(QP(Hv, fv, A, b), x0=np.full(n, 0.5)).x


@jitable
def box2(h11: float, h12: float, h22: float, g1: float, g2: float) -> tuple[float, float]:
    """The two-variable box QP in scalars (the GPC's hot path, Nu = 2).

    The unconstrained minimiser if it lies in the box; otherwise the minimum is
    on the boundary: first the edges the unconstrained point crosses are tried
    with a KKT check, and failing that the best of the four edges' own
    minimisers, which is exact. Plain Python here; the compiled closed loop
    compiles the same function in (``ehb.control.compiled``).
    """
    det = h11 * h22 - h12 * h12
    v1 = (h12 * g2 - h22 * g1) / det
    v2 = (h12 * g1 - h11 * g2) / det
    if 0.0 <= v1 <= 1.0 and 0.0 <= v2 <= 1.0:
        return v1, v2
    # Put a violated coordinate on its bound and minimise over the other: the
    # other then meets its KKT condition by construction, so the pair is the
    # optimum if the bound coordinate's gradient points out of the box.
    if v1 < 0.0 or v1 > 1.0:
        a = 0.0 if v1 < 0.0 else 1.0
        c = pmin(pmax(-(g2 + h12 * a) / h22, 0.0), 1.0)
        grad = g1 + h11 * a + h12 * c
        if (grad >= 0.0) if a == 0.0 else (grad <= 0.0):
            return a, c
    if v2 < 0.0 or v2 > 1.0:
        c = 0.0 if v2 < 0.0 else 1.0
        a = pmin(pmax(-(g1 + h12 * c) / h11, 0.0), 1.0)
        grad = g2 + h22 * c + h12 * a
        if (grad >= 0.0) if c == 0.0 else (grad <= 0.0):
            return a, c
    best_a, best_c = 0.0, 0.0
    best_j = math.inf
    for case in range(4):                 # a = 0, a = 1, c = 0, c = 1
        val = 0.0 if case % 2 == 0 else 1.0
        if case < 2:
            a = val
            c = pmin(pmax(-(g2 + h12 * val) / h22, 0.0), 1.0)
        else:
            c = val
            a = pmin(pmax(-(g1 + h12 * val) / h11, 0.0), 1.0)
        j = 0.5 * (h11 * a * a + 2.0 * h12 * a * c + h22 * c * c) + g1 * a + g2 * c
        if j < best_j:
            best_j, best_a, best_c = j, a, c
    return best_a, best_c
