"""Least-squares estimators: batch LS, RLS and forgetting-factor RLS (eqs 15-16).

They serve identification (``ehb.ident``) and the self-tuning GPC
(``ehb.control.selftuning``) alike, so they live below both.

Symbols: ``theta`` parameter vector, ``phi`` regressor, ``P`` covariance,
``K`` gain, ``lambda_f`` forgetting factor, ``e`` prior prediction error.

    K(k)     = P(k-1) phi(k) / (lambda_f + phi(k)' P(k-1) phi(k))     (eq 15)
    theta(k) = theta(k-1) + K(k) [y(k) - phi(k)' theta(k-1)]          (eq 15)
    P(k)     = (1/lambda_f) [I - K(k) phi(k)'] P(k-1)                 (eq 15)

``P`` is propagated in the algebraically equal Joseph form
``[(I - K phi') P (I - K phi')' + lambda_f K K'] / lambda_f``, a sum of positive
semi-definite terms, so that rounding cannot make it indefinite; it is kept
exactly symmetric, and its trace is capped (``trace_max``) so that forgetting
without excitation (a held input, a stuck sensor) cannot blow it up.

Estimators are streaming strategy objects with ``update(phi, y)`` and the
current ``theta`` and ``P`` as attributes (SysIdentPy's habit).
"""

from __future__ import annotations

import math

import numpy as np


def arx_regressors(u: np.ndarray, y: np.ndarray, na: int, nb: int,
                   d: int) -> tuple[np.ndarray, np.ndarray]:
    """Regressor matrix and targets of ``y(k) = phi(k)' theta`` for one record.

    ``phi(k) = [-y(k-1) .. -y(k-na), u(k-1-d) .. u(k-nb-d)]``; rows start at the
    first ``k`` with a full past.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise ValueError("u and y must be 1-D arrays of equal length")
    k0 = max(na, nb + d)
    n = y.size
    if n <= k0:
        raise ValueError(f"a record of {n} samples is too short for na={na}, nb={nb}, d={d}")
    cols = [-y[k0 - i:n - i] for i in range(1, na + 1)]
    cols += [u[k0 - 1 - d - j:n - 1 - d - j] for j in range(nb)]
    return np.column_stack(cols), y[k0:]


def stack_records(records: list[tuple[np.ndarray, np.ndarray]], na: int, nb: int,
                  d: int) -> tuple[np.ndarray, np.ndarray]:
    """Regressors of several separate records (no regressor spans two records)."""
    parts = [arx_regressors(u, y, na, nb, d) for u, y in records]
    return np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def batch_ls(Phi: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Least-squares ``theta`` minimising ``||Y - Phi theta||`` (via SVD)."""
    theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    return np.asarray(theta)


class RLS:
    """Recursive least squares with forgetting factor ``lambda_f`` (eqs 15-16).

    Parameters
    ----------
    n_params : int
        Length of ``theta``.
    lambda_f : float
        Forgetting factor in (0, 1]; 1 is plain RLS (the offline reference models).
    P0 : float
        Initial covariance ``P(0) = P0 * I``; 10^6 is inferred: the paper prints
        "10 I" next to eq 16, with the exponent lost.
    theta0 : array_like, optional
        Initial estimate (default zeros).
    trace_max : float
        Upper bound of ``trace(P)``; ``P`` is scaled down onto it when exceeded.
    """

    def __init__(self, n_params: int, lambda_f: float = 1.0, P0: float = 1e6,
                 theta0: np.ndarray | None = None, trace_max: float | None = None) -> None:
        if not (0.0 < lambda_f <= 1.0):
            raise ValueError(f"lambda_f must lie in (0, 1], got {lambda_f!r}")
        if not (math.isfinite(P0) and P0 > 0.0):
            raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
        self.n = int(n_params)
        self.lambda_f = float(lambda_f)
        self.P0 = float(P0)
        self.trace_max = float(trace_max) if trace_max is not None else 10.0 * P0 * self.n
        self._theta0 = np.zeros(self.n) if theta0 is None else np.array(theta0, dtype=float)
        if self._theta0.shape != (self.n,):
            raise ValueError(f"theta0 must have {self.n} elements, got {self._theta0.shape}")
        self.reset()

    def reset(self) -> None:
        """Back to ``theta(0)`` and ``P(0)``."""
        self.theta = self._theta0.copy()
        self.P = self.P0 * np.eye(self.n)
        self.updates = 0
        self.skipped = 0

    def update(self, phi: np.ndarray, y: float) -> float:
        """One measurement; returns the prior error ``y - phi' theta(k-1)``.

        Non-finite data are skipped (counted in ``skipped``), never absorbed.
        """
        phi = np.asarray(phi, dtype=float)
        e = float(y - phi @ self.theta)
        if not (math.isfinite(e) and np.all(np.isfinite(phi))):
            self.skipped += 1
            return e
        lam = self.lambda_f
        Pphi = self.P @ phi
        # K = P phi / (lambda_f + phi' P phi)   (eq 15)
        K = Pphi / (lam + phi @ Pphi)
        # theta = theta + K e                   (eq 15)
        self.theta = self.theta + K * e
        # P = (1/lambda_f)(I - K phi') P        (eq 15), in Joseph form
        IKp = np.eye(self.n) - np.outer(K, phi)
        P = (IKp @ self.P @ IKp.T + lam * np.outer(K, K)) / lam
        P = 0.5 * (P + P.T)
        tr = float(np.trace(P))
        if tr > self.trace_max:
            P *= self.trace_max / tr
        self.P = P
        self.updates += 1
        return e


class FFRLS(RLS):
    """Forgetting-factor RLS for online use (eqs 15-16, the bench's self-tuning).

    ``lambda_f = 0.999`` (memory of about 1000 samples) and ``theta(0)`` from a
    stored model. ``P0`` defaults to 10^2 rather than RLS's 10^6: the stored
    model is trusted, so the first samples refine it instead of overwriting it
    (our choice; the paper gives no value).
    """

    def __init__(self, theta0: np.ndarray, lambda_f: float = 0.999, P0: float = 1e2,
                 trace_max: float | None = None) -> None:
        theta0 = np.asarray(theta0, dtype=float)
        super().__init__(theta0.size, lambda_f=lambda_f, P0=P0, theta0=theta0,
                         trace_max=trace_max)
