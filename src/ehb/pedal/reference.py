"""Reference pressure from the pedal (eqs 21-22).

    dmc_raw = pi * lp * theta_p / 180                                    (eq 21)
    yr = 0                                   for dmc < 2 mm              (eq 22)
    yr = k1 exp(-((dmc - k2)/k3)^2) - k4     for dmc >= 2 mm

with ``k1..k4 = 8.35, 18.73, 8.98, 0.24`` (MPa, mm, mm, MPa). The Gaussian form
is inferred (docs/model.md §19): it gives 0.02 MPa at the 2 mm idle travel and about
8 MPa at the full 18 mm. Above the top of the fit (18 mm) the pressure is held
at its value there. A user's lookup table replaces the fit (``TableMap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def travel_from_angle(angle_deg: np.ndarray | float, lever_mm: float) -> np.ndarray:
    """Eq 21: master-cylinder travel (mm) from the pedal angle (degrees)."""
    return np.asarray(angle_deg) * math.pi * lever_mm / 180.0


@dataclass(frozen=True)
class GaussianMap:
    """Eq 22 with its fitted coefficients; ``idle_mm`` and ``top_mm`` bound it."""

    k1: float = 8.35
    k2: float = 18.73
    k3: float = 8.98
    k4: float = 0.24
    idle_mm: float = 2.0
    top_mm: float = 18.0

    def __call__(self, travel_mm: np.ndarray | float) -> np.ndarray:
        d = np.minimum(np.asarray(travel_mm, dtype=float), self.top_mm)
        y = self.k1 * np.exp(-((d - self.k2) / self.k3) ** 2) - self.k4
        return np.where(d < self.idle_mm, 0.0, np.maximum(y, 0.0))

    def scalar(self, travel_mm: float) -> float:
        d = min(travel_mm, self.top_mm)
        if d < self.idle_mm:
            return 0.0
        return max(self.k1 * math.exp(-((d - self.k2) / self.k3) ** 2) - self.k4, 0.0)


@dataclass(frozen=True)
class TableMap:
    """A user's pedal map: travel (mm, increasing) to pressure (MPa), linear between."""

    travel_mm: np.ndarray
    pressure_mpa: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.travel_mm, dtype=float)
        p = np.asarray(self.pressure_mpa, dtype=float)
        if t.ndim != 1 or t.shape != p.shape or t.size < 2:
            raise ValueError("pedal map table needs two 1-D columns of equal length >= 2")
        if np.any(np.diff(t) <= 0):
            raise ValueError("pedal map travel must increase strictly")
        if np.any(p < 0) or not np.all(np.isfinite(p)):
            raise ValueError("pedal map pressures must be finite and >= 0")
        object.__setattr__(self, "travel_mm", t)
        object.__setattr__(self, "pressure_mpa", p)

    def __call__(self, travel_mm: np.ndarray | float) -> np.ndarray:
        return np.interp(travel_mm, self.travel_mm, self.pressure_mpa)

    def scalar(self, travel_mm: float) -> float:
        return float(np.interp(travel_mm, self.travel_mm, self.pressure_mpa))
