"""Pedal feel simulator (eqs 19-20) and the vacuum-booster reference pedal (Figs 10-11).

The passive PFS: three springs on the PFS piston, balanced by the pedal force
through the pedal ratio and the piston areas (eq 19, inferred layout, docs/model.md §18):

    Fp (Lp/lp) (Amc/As) = F(dmc),   dF/ddmc = ki                          (eq 19)
    ki = ka kb/(ka + kb) on [0.5, 4),  kb on [4, 12),  kb + kc on [12, 18] (eq 20)

with a preload of about 50 N at the pedal at the end of the 0.5 mm idle
travel. The paper sizes the springs from a vacuum booster's depressing F-D
curve: fit a continuous piecewise-linear curve with knees at 4 and 12 mm to the
VBB data, read the three slopes, and solve eq 20 for ka, kb, kc
(``fit_springs``). The VBB data here are a synthetic measurement of a typical
booster pedal (knots below), with its P-D curve the eq 22 fit plus scatter.

Symbols: ``Fp`` pedal force (N), ``dmc`` master-cylinder travel (mm), ``Lp/lp``
pedal ratio, ``As``, ``Amc`` PFS and master-cylinder piston areas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from ehb.pedal.reference import GaussianMap

#: a typical vacuum-booster pedal, pedal force (N) against master-cylinder
#: travel (mm), depressing: idle travel, jump to the 50 N preload, soft then hard
VBB_FD_KNOTS = (np.array([0.0, 0.5, 2.0, 4.0, 8.0, 12.0, 15.0, 18.0]),
                np.array([0.0, 50.0, 56.0, 64.0, 93.0, 126.0, 185.0, 280.0]))
KNEES_MM = (0.5, 4.0, 12.0, 18.0)


@dataclass(frozen=True)
class PFSParams:
    """Geometry and springs of the PFS; stiffness in N/mm at the PFS piston.

    The default springs are what ``fit_springs`` sizes from the VBB data (seed 0).
    """

    pedal_ratio: float = 3.6            # Lp/lp
    area_ratio: float = 0.81            # As/Amc: 20 mm PFS piston, 22.2 mm master cylinder
    preload_n: float = 50.1             # at the pedal, at the end of the idle travel
    ka: float = 42.9
    kb: float = 30.8
    kc: float = 77.6
    friction_n: float = 6.0             # at the pedal, what the test rig adds on apply

    @property
    def scale(self) -> float:
        """Pedal force per newton on the PFS piston: (lp/Lp)(As/Amc)."""
        return self.area_ratio / self.pedal_ratio

    def stiffness(self, d_mm: np.ndarray) -> np.ndarray:
        """Eq 20: ki at the PFS piston over the travel."""
        d = np.asarray(d_mm, dtype=float)
        k1 = self.ka * self.kb / (self.ka + self.kb)
        return np.select([d < KNEES_MM[0], d < KNEES_MM[1], d < KNEES_MM[2]],
                         [0.0, k1, self.kb], self.kb + self.kc)

    def force(self, d_mm: np.ndarray, with_friction: bool = False) -> np.ndarray:
        """Pedal force (N) at travel ``d_mm`` (eq 19, depressing)."""
        d = np.clip(np.asarray(d_mm, dtype=float), 0.0, KNEES_MM[-1])
        k1 = self.ka * self.kb / (self.ka + self.kb)
        s = self.scale
        seg1 = np.clip(d - KNEES_MM[0], 0.0, KNEES_MM[1] - KNEES_MM[0])
        seg2 = np.clip(d - KNEES_MM[1], 0.0, KNEES_MM[2] - KNEES_MM[1])
        seg3 = np.clip(d - KNEES_MM[2], 0.0, KNEES_MM[3] - KNEES_MM[2])
        spring = k1 * seg1 + self.kb * seg2 + (self.kb + self.kc) * seg3
        idle = np.clip(d / KNEES_MM[0], 0.0, 1.0) * self.preload_n
        f = idle + s * spring
        if with_friction:
            f = f + np.where(d > KNEES_MM[0], self.friction_n, 0.0)
        return np.asarray(f)


def vbb_force_data(step_mm: float = 0.2, noise_n: float = 1.5,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic VBB depressing F-D test data: travel (mm), pedal force (N)."""
    d = np.arange(0.0, 18.0 + 1e-9, step_mm)
    f = PchipInterpolator(*VBB_FD_KNOTS)(d)
    rng = np.random.default_rng(seed)
    return d, f + noise_n * rng.standard_normal(d.size) * (d > 0.5)


def vbb_pressure_data(seed: int = 0, fast: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic VBB P-D test data: eq 22's curve with test scatter (slow or fast)."""
    rng = np.random.default_rng(seed + (1 if fast else 0))
    d = np.arange(0.0, 18.0 + 1e-9, 0.25 if not fast else 0.5)
    p = GaussianMap()(d) * (1.0 + 0.02 * rng.standard_normal(d.size)) + 0.03 * rng.standard_normal(
        d.size) * (d > 2.0)
    return d, np.maximum(p, 0.0)


def fit_springs(d_mm: np.ndarray, force_n: np.ndarray,
                base: PFSParams | None = None) -> tuple[PFSParams, np.ndarray]:
    """Size ka, kb, kc from a VBB F-D curve (eq 20); the PFS and the pedal slopes.

    A continuous piecewise-linear curve with knees at 4 and 12 mm is fitted by
    least squares to the data above the idle travel; its slopes s1 < s2 < s3
    (N/mm at the pedal) give ``ki = si / scale`` and then ``kb = k2``,
    ``ka = k1 kb/(kb - k1)``, ``kc = k3 - kb``; the preload is the fit at 0.5 mm.
    """
    p = base if base is not None else PFSParams()
    d = np.asarray(d_mm, dtype=float)
    f = np.asarray(force_n, dtype=float)
    m = d >= KNEES_MM[0]
    x = d[m] - KNEES_MM[0]
    X = np.column_stack([np.ones(x.size), x, np.maximum(0.0, d[m] - KNEES_MM[1]),
                         np.maximum(0.0, d[m] - KNEES_MM[2])])
    c, *_ = np.linalg.lstsq(X, f[m], rcond=None)
    slopes = np.array([c[1], c[1] + c[2], c[1] + c[2] + c[3]])
    k1, k2, k3 = slopes / p.scale
    if not (0 < k1 < k2 < k3):
        raise ValueError(f"the F-D curve's slopes {slopes.round(2).tolist()} N/mm must "
                         "increase for a three-spring PFS (eq 20)")
    kb = k2
    ka = k1 * kb / (kb - k1)
    kc = k3 - kb
    return PFSParams(p.pedal_ratio, p.area_ratio, float(c[0]), float(ka), float(kb),
                     float(kc), p.friction_n), slopes


def vbb_pressure(t: np.ndarray, travel_mm: np.ndarray, lag_s: float = 0.015) -> np.ndarray:
    """Wheel pressure of the vacuum booster: its P-D curve through a hydraulic lag.

    The pedal rod is rigidly connected to the hydraulic loop, so the pressure
    follows the travel with only a short first-order lag (``lag_s``).
    """
    target = GaussianMap()(travel_mm)
    out = np.empty_like(target)
    dt = float(t[1] - t[0])
    a = dt / (lag_s + dt)
    acc = float(target[0])
    for k, v in enumerate(target):
        acc += a * (float(v) - acc)
        out[k] = acc
    return out
