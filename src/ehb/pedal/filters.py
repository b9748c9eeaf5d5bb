"""Pedal travel filters: the Levant differentiator (eq 23) and a Kalman filter.

Levant's two-sliding-mode (super-twisting) exact differentiator on the raw
travel ``f``:

    dx/dt  = d1 - lambda |x - f|^(1/2) sign(x - f)                       (eq 23)
    dd1/dt = -alpha sign(x - f)

``x`` is the filtered travel ``dmc``, ``d1`` its speed. It converges in finite
time when ``alpha > C`` and ``lambda^2 >= 4 C (alpha + C)/(alpha - C)``, ``C``
the Lipschitz bound of the signal's derivative (the largest pedal
acceleration it can follow exactly).

Discretisation: explicit Euler with ``substeps`` per sensor sample (default 10,
so 1 ms), the raw sample held between samples. Why: at the 10 ms sensor step an
explicit step of the discontinuous right-hand side chatters with an amplitude
of about ``alpha h^2`` and an offset of ``lambda sqrt(alpha) h``; at 1 ms both
are far below the 0.1 mm resolution, and a substep costs a few flops.

The Kalman filter is the constant-velocity model (position, speed) with white
acceleration noise of intensity ``q`` (mm^2/s^3) and measurement variance
``r``; ``tune_kalman`` picks ``q`` by the smallest RMS speed error on a
training record with a known true speed (not the record it is compared on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LevantSettings:
    """``alpha`` (mm/s^2), ``lam`` (mm^0.5/s), sample time and substeps."""

    alpha: float = 100.0
    lam: float = 44.0
    dt_s: float = 0.01
    substeps: int = 10

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and self.lam > 0 and self.dt_s > 0):
            raise ValueError("Levant alpha, lam and dt_s must be > 0")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError("Levant substeps must be a whole number >= 1")

    def condition(self, C: float) -> bool:
        """Eq 23's convergence condition for a Lipschitz bound ``C``."""
        return 0.0 < C < self.alpha and self.lam ** 2 >= 4 * C * (self.alpha + C) / (
            self.alpha - C)

    def admissible_C(self) -> float:
        """The largest ``C`` for which the condition holds (bisection)."""
        lo, hi = 0.0, self.alpha
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if self.condition(mid):
                lo = mid
            else:
                hi = mid
        return lo


class LevantDifferentiator:
    """Streaming eq 23: ``step(raw_travel_mm) -> (travel_mm, speed_mm_s)``."""

    def __init__(self, settings: LevantSettings | None = None) -> None:
        self.settings = settings if settings is not None else LevantSettings()
        self.dt_s = self.settings.dt_s
        self.reset()

    def reset(self) -> None:
        self.x: float | None = None
        self.d1 = 0.0

    def step(self, f: float) -> tuple[float, float]:
        s = self.settings
        if self.x is None:
            self.x = f
            return f, 0.0
        h = s.dt_s / s.substeps
        x, d1, lam, alpha = self.x, self.d1, s.lam, s.alpha
        for _ in range(s.substeps):
            e = x - f
            sg = 1.0 if e > 0 else (-1.0 if e < 0 else 0.0)
            # dx/dt = d1 - lambda |x - f|^(1/2) sign(x - f);  dd1/dt = -alpha sign(x - f)
            x += h * (d1 - lam * math.sqrt(abs(e)) * sg)
            d1 -= h * alpha * sg
        self.x, self.d1 = x, d1
        return x, d1


class KalmanFilter2:
    """Constant-velocity Kalman filter: ``step(z) -> (position, speed)``."""

    def __init__(self, dt_s: float, q: float, r: float) -> None:
        if not (dt_s > 0 and q > 0 and r > 0):
            raise ValueError("Kalman dt_s, q and r must be > 0")
        self.dt_s = dt_s
        h = dt_s
        self.F = np.array([[1.0, h], [0.0, 1.0]])
        # Q for white acceleration of intensity q (continuous model, discretised)
        self.Q = q * np.array([[h ** 3 / 3, h ** 2 / 2], [h ** 2 / 2, h]])
        self.R = r
        self.q = q
        self.reset()

    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P = np.diag([self.R, 1e4])

    def step(self, z: float) -> tuple[float, float]:
        if self.x is None:
            self.x = np.array([z, 0.0])
            return z, 0.0
        # predict: x = F x, P = F P F' + Q
        x = self.F @ self.x
        P = self.F @ self.P @ self.F.T + self.Q
        # update: K = P H' / (H P H' + R), H = [1, 0]
        S = P[0, 0] + self.R
        K = P[:, 0] / S
        x = x + K * (z - x[0])
        P = P - np.outer(K, P[0, :])
        self.x, self.P = x, 0.5 * (P + P.T)
        return float(x[0]), float(x[1])


def run_filter(filt: LevantDifferentiator | KalmanFilter2,
               raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Filter a whole record of raw samples; travel and speed arrays."""
    filt.reset()
    out = np.array([filt.step(float(z)) for z in raw])
    return out[:, 0], out[:, 1]


def tune_kalman(raw: np.ndarray, true_speed: np.ndarray, dt_s: float, r: float,
                q_grid: np.ndarray | None = None) -> float:
    """The ``q`` that gives the smallest RMS speed error on a training record."""
    grid = q_grid if q_grid is not None else np.logspace(1, 7, 49)
    best_q, best = float(grid[0]), math.inf
    for q in grid:
        _, v = run_filter(KalmanFilter2(dt_s, float(q), r), raw)
        err = float(np.sqrt(np.mean((v - true_speed) ** 2)))
        if err < best:
            best_q, best = float(q), err
    return best_q
