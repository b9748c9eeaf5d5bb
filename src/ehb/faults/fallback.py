"""The hydraulic fallback: the driver's foot on the master cylinder (docs/model.md §22).

When the unit loses power or gives up, every valve is de-energised: the
normally closed valves 1, 3, 5 cut the pump circuit off, the normally open
valves 2 and 4 connect the master cylinder to the wheel cylinders, and the
pedal feel simulator is bypassed. The driver's pedal force then makes the wheel
pressure, without boost. Force balance on the master-cylinder piston:

    Fp * i_p * eta = p * A_mc + F0 + k_s * s              (piston)
    s = s0 + V(p) / A_mc                                  (travel that pushes the volume)
    V(p) = (Cw + Ch) * p   [+ Vsoft * (1 - exp(-p/psoft)) with the soft P-V law]   (§5)

with the lines' resistance ``RT + RH`` (§4) in front of the wheel compliance,
so the wheel pressure lags the master cylinder by ``tau = (RT + RH)(Cw + Ch)``.

Symbols: ``Fp`` pedal force (N), ``i_p`` pedal ratio, ``eta`` pedal and
master-cylinder efficiency, ``A_mc`` master-cylinder area (m^2), ``F0``
return-spring preload (N), ``k_s`` its rate (N/m), ``s`` piston travel (m),
``s0`` the dead stroke that closes the compensation port (m), ``p`` pressure (Pa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ehb.params import PlantParams
from ehb.pedal.pfs import KNEES_MM, PFSParams
from ehb.pedal.reference import GaussianMap


@dataclass(frozen=True)
class MasterCylinder:
    """The master cylinder and pedal that brake in fallback (values: docs/model.md §22).

    Parameters
    ----------
    bore_mm : float
        Master-cylinder bore; 22.2 mm (7/8 in), the one the PFS's area ratio assumes.
    pedal_ratio : float
        Pedal lever ratio ``i_p``; 3.6, as the PFS's (``PFSParams.pedal_ratio``).
    efficiency : float
        Pedal linkage and seal efficiency ``eta``.
    preload_n, spring_n_per_mm : float
        Return spring preload ``F0`` and rate ``k_s`` at the piston.
    dead_stroke_mm, max_stroke_mm : float
        Travel to close the compensation port ``s0``; full stroke.
    """

    bore_mm: float = 22.2
    pedal_ratio: float = 3.6
    efficiency: float = 0.9
    preload_n: float = 30.0
    spring_n_per_mm: float = 1.5
    dead_stroke_mm: float = 1.5
    max_stroke_mm: float = 36.0

    def __post_init__(self) -> None:
        checks = (("bore_mm", 5.0, 60.0), ("pedal_ratio", 1.0, 10.0), ("efficiency", 0.3, 1.0),
                  ("preload_n", 0.0, 500.0), ("spring_n_per_mm", 0.0, 100.0),
                  ("dead_stroke_mm", 0.0, 10.0), ("max_stroke_mm", 5.0, 80.0))
        for name, lo, hi in checks:
            v = getattr(self, name)
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"master cylinder {name} must lie in [{lo:g}, {hi:g}], got {v!r}")
        if self.dead_stroke_mm >= self.max_stroke_mm:
            raise ValueError("master cylinder dead_stroke_mm must be below max_stroke_mm")

    @property
    def area_m2(self) -> float:
        """A_mc = pi d^2 / 4."""
        return math.pi * (self.bore_mm * 1e-3) ** 2 / 4.0

    def volume_m3(self, params: PlantParams, p_pa: float) -> float:
        """V(p): what the wheels and hose take up at ``p_pa`` (§5)."""
        C = params.wheel.volume_m3 / params.wheel.bulk_modulus_pa \
            + params.line.hose_compliance_m3_per_pa
        v = C * p_pa
        if params.wheel.pv_nonlinear:
            w = params.wheel
            v += w.pv_soft_volume_m3 * (1.0 - math.exp(-p_pa / w.pv_soft_pressure_pa))
        return v

    def _residual(self, params: PlantParams, force_n: float, p_pa: float) -> float:
        A = self.area_m2
        s = self.dead_stroke_mm * 1e-3 + self.volume_m3(params, p_pa) / A
        # Fp i_p eta = p A_mc + F0 + k_s s        (piston force balance)
        return force_n * self.pedal_ratio * self.efficiency - (
            p_pa * A + self.preload_n + self.spring_n_per_mm * 1e3 * s)

    def pressure_mpa(self, force_n: float, params: PlantParams | None = None) -> float:
        """Static wheel pressure (MPa) in fallback for pedal force ``force_n`` (N)."""
        p = params if params is not None else PlantParams()
        if not (math.isfinite(force_n) and force_n >= 0.0):
            raise ValueError(f"pedal force must be a number of newtons >= 0, got {force_n!r}")
        if self._residual(p, force_n, 0.0) <= 0.0:
            return 0.0                                   # the port is not even closed
        hi = force_n * self.pedal_ratio * self.efficiency / self.area_m2
        p_pa = float(brentq(lambda x: self._residual(p, force_n, x), 0.0, hi, xtol=1.0))
        # the piston bottoms out: no more volume, the pressure stops there
        v_max = (self.max_stroke_mm - self.dead_stroke_mm) * 1e-3 * self.area_m2
        if self.volume_m3(p, p_pa) > v_max:
            p_pa = float(brentq(lambda x: self.volume_m3(p, x) - v_max, 0.0, p_pa, xtol=1.0))
        return p_pa * 1e-6

    def pedal_travel_mm(self, pressure_mpa: float, params: PlantParams | None = None) -> float:
        """Pedal travel (mm) the driver needs for ``pressure_mpa`` in fallback."""
        p = params if params is not None else PlantParams()
        s = self.dead_stroke_mm + 1e3 * self.volume_m3(p, pressure_mpa * 1e6) / self.area_m2
        return self.pedal_ratio * min(s, self.max_stroke_mm)

    def lag_s(self, params: PlantParams | None = None) -> float:
        """tau = (RT + RH)(Cw + Ch): the wheels behind the lines (§4)."""
        p = params if params is not None else PlantParams()
        C = p.wheel.volume_m3 / p.wheel.bulk_modulus_pa + p.line.hose_compliance_m3_per_pa
        return (p.line.tube_resistance_pa_s_per_m3 + p.line.hose_resistance_pa_s_per_m3) * C


def pfs_travel_mm(force_n: float, pfs: PFSParams | None = None) -> float:
    """Travel (mm) of the by-wire pedal (on the PFS, eq 19) under ``force_n``; 18 mm at most."""
    f = pfs if pfs is not None else PFSParams()
    top = float(f.force(np.array(KNEES_MM[-1])))
    if force_n >= top:
        return KNEES_MM[-1]
    if force_n <= 0.0:
        return 0.0
    return float(brentq(lambda d: float(f.force(np.array(d))) - force_n, 0.0, KNEES_MM[-1],
                        xtol=1e-6))


def normal_pressure_mpa(force_n: float, pfs: PFSParams | None = None) -> float:
    """The reference (MPa) the by-wire unit brakes to under ``force_n``: eq 19, then eq 22."""
    return float(GaussianMap().scalar(pfs_travel_mm(force_n, pfs)))


def force_for_reference_n(pressure_mpa: np.ndarray, pfs: PFSParams | None = None) -> np.ndarray:
    """The pedal force (N) that asks, by wire, for ``pressure_mpa``: eq 22 inverted, then eq 19.

    For maneuvers that give a reference but no pedal: the driver who wants that
    pressure presses this hard (above eq 22's 8.06 MPa at 18 mm: the force at 18 mm).
    """
    f = pfs if pfs is not None else PFSParams()
    d = np.linspace(GaussianMap().idle_mm, KNEES_MM[-1], 801)
    ref = GaussianMap()(d)
    travel = np.interp(np.asarray(pressure_mpa, dtype=float), ref, d, left=0.0)
    return np.asarray(f.force(travel))


def fallback_table(forces_n: tuple[float, ...] = (300.0, 500.0),
                   params: PlantParams | None = None,
                   cylinder: MasterCylinder | None = None) -> list[dict[str, float]]:
    """Pressure and pedal travel in fallback against normal operation, per pedal force."""
    mc = cylinder if cylinder is not None else MasterCylinder()
    rows = []
    for F in forces_n:
        p_fb = mc.pressure_mpa(F, params)
        rows.append({"pedal_force_n": F, "fallback_pressure_mpa": p_fb,
                     "fallback_pedal_travel_mm": mc.pedal_travel_mm(p_fb, params),
                     "normal_pressure_mpa": normal_pressure_mpa(F),
                     "normal_pedal_travel_mm": pfs_travel_mm(F)})
    return rows


def fallback_pressure_mpa(t_s: np.ndarray, force_n: np.ndarray,
                          params: PlantParams | None = None,
                          cylinder: MasterCylinder | None = None) -> np.ndarray:
    """Wheel pressure (MPa) over time in fallback, for the pedal force ``force_n`` (N) at ``t_s``.

    The master cylinder's static pressure for each force, behind the lines'
    first-order lag ``tau`` (``MasterCylinder.lag_s``), exact for a force held
    over each step: ``p(k+1) = p(k) + (1 - exp(-dt/tau)) (p_mc(k) - p(k))``,
    from ``p(0) = 0`` (what ``FaultyPlant`` does tick by tick).
    """
    mc = cylinder if cylinder is not None else MasterCylinder()
    t = np.asarray(t_s, dtype=float)
    f = np.asarray(force_n, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError("t_s and force_n must be 1-D arrays of one length")
    tau = mc.lag_s(params)
    p_mc = np.array([mc.pressure_mpa(float(x), params) for x in f])
    p = np.zeros(t.size)
    for k in range(t.size - 1):
        a = 1.0 - math.exp(-(t[k + 1] - t[k]) / tau)
        p[k + 1] = p[k] + a * (p_mc[k] - p[k])
    return p
