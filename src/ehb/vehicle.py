"""A longitudinal vehicle braked by the EHB's wheel pressure: what the pressure means for the car.

A two-axle, straight-line model (one wheel per axle side, the two sides alike):
the body's speed ``v``, the front and rear wheel speeds ``omega_f``, ``omega_r``,
and the travelled distance ``x``, driven by the wheel-cylinder pressure ``p``.

    T_i   = 2 mu_pad A_i r_i p                          brake torque per wheel   (1)
    s_i   = (v - omega_i R) / max(v, v_min)             longitudinal slip        (2)
    mu(s) = c1 (1 - exp(-c2 s)) - c3 s                  Burckhardt's law         (3)
    Fz_f  = m (g b + a h) / L,  Fz_r = m (g l_f - a h) / L   load transfer       (4)
    m a   = mu_f Fz_f + mu_r Fz_r + F_aero + F_roll     body, a the deceleration (5)
    J omega_i' = mu_i Fz_i R / 2 - T_i tanh(omega_i / omega_eps)   each wheel   (6)
    F_aero = rho Cd A v^2 / 2,  F_roll = f_r m g tanh(v / v_eps)                 (7)

(1) is the disc brake's brake factor 2 mu_pad (two pad faces of a floating
caliper; Limpert, *Brake Design and Safety*, 3rd ed., SAE 2011, ch. 3);
(3) Burckhardt's tyre law (Burckhardt, *Fahrwerktechnik: Radschlupf-
Regelsysteme*, Vogel 1993) with the coefficients of each road as tabulated in
Kiencke and Nielsen, *Automotive Control Systems*, 2nd ed., Springer 2005, §7.2;
(4) the static axle loads plus the braking load transfer (Gillespie,
*Fundamentals of Vehicle Dynamics*, SAE 1992, ch. 3); (5) is linear in ``a``
and solved for it at each instant. The wheel's brake torque (6) is a Coulomb
friction regularised by ``tanh``, so a locked wheel holds at ``omega ~ 0``
instead of turning backwards; (2) and (7) are regularised below ``v_min`` and
``v_eps`` (the usual low-speed fix of slip models). Both axles see the same
pressure (inferred: the paper's unit feeds one brake circuit; no
proportioning valve). There is no ABS: a wheel whose slip passes the peak of
(3) runs into lock, and the run reports when each axle locked.

Symbols: ``v`` m/s, ``x`` m, ``omega`` rad/s, ``p`` MPa, ``T`` N m, ``s`` slip
(0 rolling, 1 locked), ``a`` deceleration m/s^2 (positive braking), ``m`` kg,
``L``, ``l_f``, ``b``, ``h``, ``R``, ``r_i`` m, ``A_i`` piston area m^2.

Metrics (``stopping_metrics``), timed from the brake onset (the driver's first
pedal movement, ECE R13-H's "actuation of the control"): stopping distance and
time, the mean fully developed deceleration of ECE R13-H (Annex 3, between
0.8 v0 and 0.1 v0), and the time to reach 0.5 g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.integrate import solve_ivp

#: standard gravity (m/s^2)
G_M_S2 = 9.80665
#: a wheel counts as locked once its slip passes this
LOCK_SLIP = 0.95
#: the run ends when the body's speed falls below this (m/s)
STOP_SPEED_M_S = 0.01


@dataclass(frozen=True)
class Road:
    """Burckhardt's coefficients ``c1``, ``c2``, ``c3`` of eq (3)."""

    name: str
    c1: float
    c2: float
    c3: float

    def mu(self, slip: np.ndarray | float) -> np.ndarray:
        """Friction coefficient at ``slip`` (eq 3)."""
        s = np.asarray(slip, dtype=float)
        # mu(s) = c1 (1 - exp(-c2 s)) - c3 s   (eq 3)
        return self.c1 * (1.0 - np.exp(-self.c2 * s)) - self.c3 * s

    def peak(self) -> tuple[float, float]:
        """The slip of the friction peak and the peak: ``s* = ln(c1 c2 / c3) / c2``."""
        s = math.log(self.c1 * self.c2 / self.c3) / self.c2
        return s, float(self.mu(s))


#: Burckhardt's coefficients as tabulated by Kiencke and Nielsen (2005), §7.2
ROADS: dict[str, Road] = {
    "dry": Road("dry asphalt", 1.2801, 23.99, 0.52),
    "wet": Road("wet asphalt", 0.857, 33.822, 0.347),
}


@dataclass(frozen=True)
class VehicleParams:
    """A mid-size passenger car (front-engined, 1.5 t empty) with disc brakes all round.

    Sources of the defaults: the geometry is typical of the class (Gillespie
    1992, ch. 3); ``mass_kg`` is the car laden (1500 kg empty plus 350 kg of
    occupants and luggage), the maximum mass at which ECE R13-H's Type-0 test
    brakes it (the CoG is kept where it is empty, a simplification); the rolling
    radius is that of a 205/55 R16 tyre (0.316 m unladen, 0.30 m rolling) and the
    inertia of wheel, tyre and disc 1 kg m^2 per wheel, the order of the values in
    Kiencke and Nielsen (2005), ch. 7 (ours, not theirs); the brake sizes are
    common single-piston floating calipers (57 mm front, 30 mm rear piston)
    with a pad friction of 0.38, inside the 0.35-0.45 of Limpert (2011),
    ch. 3, chosen so the front axle takes 81 %
    of the brake force, above the ideal share at the dry-road peak (79 %), so
    the front axle always locks first (the stable order, Limpert ch. 7);
    ``rolling_resistance`` 0.013 is Wong's (*Theory of Ground Vehicles*, 4th
    ed., Wiley 2008, Table 1.1: passenger-car tyres on concrete or asphalt);
    ``drag_coefficient`` and ``frontal_area_m2`` typical of a saloon (Hucho,
    *Aerodynamics of Road Vehicles*, 4th ed., SAE 1998); air at the ISO 2533
    standard atmosphere, 15 degC at sea level.
    """

    mass_kg: float = 1850.0
    wheelbase_m: float = 2.70
    cg_to_front_m: float = 1.20
    cg_height_m: float = 0.55
    wheel_radius_m: float = 0.30
    wheel_inertia_kg_m2: float = 1.0
    piston_diameter_front_mm: float = 57.0
    piston_diameter_rear_mm: float = 30.0
    pad_friction: float = 0.38
    effective_radius_front_m: float = 0.120
    effective_radius_rear_m: float = 0.100
    drag_coefficient: float = 0.30
    frontal_area_m2: float = 2.2
    air_density_kg_m3: float = 1.225
    rolling_resistance: float = 0.013
    road: str = "dry"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "road":
                if value not in ROADS:
                    raise ValueError(f"road {value!r} is not known; choose one of "
                                     f"{', '.join(ROADS)}")
                continue
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"vehicle {f.name} must be a finite number >= 0, got {value}")
        for name in ("mass_kg", "wheelbase_m", "wheel_radius_m", "wheel_inertia_kg_m2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"vehicle {name} must be > 0")
        if not 0.0 < self.cg_to_front_m < self.wheelbase_m:
            raise ValueError(f"cg_to_front_m ({self.cg_to_front_m}) must lie strictly inside "
                             f"the wheelbase (0, {self.wheelbase_m})")

    @property
    def road_law(self) -> Road:
        return ROADS[self.road]

    def brake_gain_nm_per_mpa(self) -> tuple[float, float]:
        """Brake torque per wheel per MPa, front and rear (eq 1)."""
        out = []
        for d_mm, r_m in ((self.piston_diameter_front_mm, self.effective_radius_front_m),
                          (self.piston_diameter_rear_mm, self.effective_radius_rear_m)):
            area_m2 = math.pi / 4.0 * (d_mm * 1e-3) ** 2
            # T = 2 mu_pad A r p,  p in Pa = 1e6 p_mpa   (eq 1)
            out.append(2.0 * self.pad_friction * area_m2 * r_m * 1e6)
        return out[0], out[1]

    def front_share(self) -> float:
        """The front axle's share of the installed brake force."""
        kf, kr = self.brake_gain_nm_per_mpa()
        return kf / (kf + kr)


@dataclass(frozen=True)
class VehicleRun:
    """One stop, sampled on the time grid of the run (plus the hold after it).

    ``t`` s, ``speed_m_s``, ``distance_m``, ``decel_m_s2`` (positive braking),
    ``slip_front``/``slip_rear`` (eq 2), ``pressure_mpa`` the pressure applied.
    """

    t: np.ndarray
    speed_m_s: np.ndarray
    distance_m: np.ndarray
    decel_m_s2: np.ndarray
    slip_front: np.ndarray
    slip_rear: np.ndarray
    pressure_mpa: np.ndarray
    stopped: bool


class _Dynamics:
    """Right-hand side of eqs (1)-(7) for ``solve_ivp``; state ``[x, v, omega_f, omega_r]``."""

    v_min = 0.5          # m/s, slip denominator floor (eq 2)
    v_eps = 0.1          # m/s, rolling-resistance regularisation (eq 7)
    omega_eps = 0.05     # rad/s, Coulomb regularisation of the brake (eq 6)

    def __init__(self, veh: VehicleParams, t_p: np.ndarray, p_mpa: np.ndarray) -> None:
        self.veh, self.t_p, self.p = veh, t_p, p_mpa
        self.kf, self.kr = veh.brake_gain_nm_per_mpa()
        self.road = veh.road_law

    def pressure(self, t: float) -> float:
        return float(np.interp(t, self.t_p, self.p))    # held at its last value after

    def algebraic(self, t: float, y: np.ndarray) -> tuple[float, float, float]:
        """Deceleration and the two slips at state ``y``."""
        veh = self.veh
        v, wf, wr = float(y[1]), float(y[2]), float(y[3])
        R, m, L, h = veh.wheel_radius_m, veh.mass_kg, veh.wheelbase_m, veh.cg_height_m
        lf = veh.cg_to_front_m
        b = L - lf
        den = max(v, self.v_min)
        # s = (v - omega R) / max(v, v_min)   (eq 2)
        sf, sr = (v - wf * R) / den, (v - wr * R) / den
        mf, mr = float(self.road.mu(sf)), float(self.road.mu(sr))
        # F_aero = rho Cd A v^2 / 2, F_roll = f_r m g tanh(v / v_eps)   (eq 7)
        drag = (0.5 * veh.air_density_kg_m3 * veh.drag_coefficient * veh.frontal_area_m2 * v * v
                + veh.rolling_resistance * m * G_M_S2 * math.tanh(v / self.v_eps))
        # m a = mu_f m (g b + a h)/L + mu_r m (g l_f - a h)/L + drag, solved for a   (eqs 4, 5)
        a = ((m * G_M_S2 * (mf * b + mr * lf) / L + drag)
             / (m - (mf - mr) * m * h / L))
        return a, sf, sr

    def __call__(self, t: float, y: np.ndarray) -> list[float]:
        veh = self.veh
        a, sf, sr = self.algebraic(t, y)
        m, L, h, R = veh.mass_kg, veh.wheelbase_m, veh.cg_height_m, veh.wheel_radius_m
        lf = veh.cg_to_front_m
        # Fz_f = m (g b + a h)/L, Fz_r = m (g l_f - a h)/L   (eq 4)
        fz_f = m * (G_M_S2 * (L - lf) + a * h) / L
        fz_r = m * (G_M_S2 * lf - a * h) / L
        p = self.pressure(t)
        dw = []
        for w, s, fz, k in ((y[2], sf, fz_f, self.kf), (y[3], sr, fz_r, self.kr)):
            # J omega' = mu Fz R / 2 - T tanh(omega / omega_eps),  T = k p   (eqs 1, 6)
            torque = k * p * math.tanh(float(w) / self.omega_eps)
            dw.append((float(self.road.mu(s)) * max(fz, 0.0) * R / 2.0 - torque)
                      / veh.wheel_inertia_kg_m2)
        return [float(y[1]), -a, dw[0], dw[1]]


def simulate_stop(t_s: np.ndarray, pressure_mpa: np.ndarray, v0_m_s: float,
                  vehicle: VehicleParams | None = None, hold_s: float = 20.0) -> VehicleRun:
    """Brake the car from ``v0_m_s`` with the wheel pressure ``pressure_mpa(t_s)``.

    Parameters
    ----------
    t_s, pressure_mpa : ndarray
        The pressure trace (s, MPa), increasing times; after its end the last
        pressure is held (the driver keeps the pedal) for up to ``hold_s``.
    v0_m_s : float
        Initial speed; the wheels start rolling freely.
    vehicle : VehicleParams, optional
        The car and its road (default: the mid-size car on dry asphalt).

    Returns
    -------
    VehicleRun
        Sampled every ``t_s`` step until the car stops (``stopped``) or the hold ends.
    """
    veh = vehicle if vehicle is not None else VehicleParams()
    t_s = np.asarray(t_s, dtype=float)
    p = np.asarray(pressure_mpa, dtype=float)
    if t_s.ndim != 1 or t_s.shape != p.shape or t_s.size < 2 or np.any(np.diff(t_s) <= 0):
        raise ValueError("the pressure trace needs increasing times and as many pressures")
    if not (math.isfinite(v0_m_s) and v0_m_s > 0):
        raise ValueError(f"the initial speed must be > 0 m/s, got {v0_m_s}")
    dyn = _Dynamics(veh, t_s, np.maximum(p, 0.0))
    dt = float(t_s[1] - t_s[0])
    t_end = float(t_s[-1]) + hold_s
    grid = np.arange(float(t_s[0]), t_end + 0.5 * dt, dt)

    def stop(t: float, y: np.ndarray) -> float:
        return float(y[1]) - STOP_SPEED_M_S

    stop.terminal = True          # type: ignore[attr-defined]
    stop.direction = -1           # type: ignore[attr-defined]
    w0 = v0_m_s / veh.wheel_radius_m
    sol = solve_ivp(dyn, (float(grid[0]), float(grid[-1])), [0.0, v0_m_s, w0, w0],
                    method="LSODA", t_eval=grid, events=stop, rtol=1e-7, atol=1e-8,
                    max_step=5 * dt)
    if sol.status < 0:
        raise RuntimeError(f"vehicle integration failed: {sol.message}")
    t, y = sol.t, sol.y
    stopped = sol.status == 1
    if stopped:                   # the stop instant itself as the last sample
        t = np.append(t, sol.t_events[0][0])
        y = np.column_stack([y, sol.y_events[0][0]])
    alg = np.array([dyn.algebraic(ti, y[:, i]) for i, ti in enumerate(t)]).reshape(-1, 3)
    return VehicleRun(t=t, speed_m_s=y[1], distance_m=y[0], decel_m_s2=alg[:, 0],
                      slip_front=alg[:, 1], slip_rear=alg[:, 2],
                      pressure_mpa=np.interp(t, t_s, p), stopped=stopped)


def _crossing(t: np.ndarray, a: np.ndarray, level: float) -> float | None:
    """First time ``a`` reaches ``level`` from below, linearly interpolated."""
    idx = np.flatnonzero(a >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    return float(np.interp(level, [a[i - 1], a[i]], [t[i - 1], t[i]]))


def stopping_metrics(run: VehicleRun, onset_s: float) -> dict[str, float | None]:
    """Stopping distance and time, MFDD (ECE R13-H) and time to 0.5 g, from ``onset_s``.

    ``None`` where the run never gets there (for example no stop within the hold).
    Also when each axle first locked (slip past ``LOCK_SLIP``) and at what pressure.
    """
    t, v, x = run.t, run.speed_m_s, run.distance_m
    i0 = int(np.searchsorted(t, onset_s))
    v0, x0 = float(v[i0]), float(x[i0])
    out: dict[str, float | None] = {
        "stopping_distance_m": float(x[-1]) - x0 if run.stopped else None,
        "time_to_stop_s": float(t[-1]) - onset_s if run.stopped else None,
    }
    # MFDD = (vb^2 - ve^2) / (2 (se - sb)), vb = 0.8 v0, ve = 0.1 v0   (ECE R13-H, Annex 3)
    tb, te = _crossing(t, -v, -0.8 * v0), _crossing(t, -v, -0.1 * v0)
    if tb is None or te is None:
        out["mean_fully_developed_decel_m_s2"] = None
    else:
        sb, se = float(np.interp(tb, t, x)), float(np.interp(te, t, x))
        out["mean_fully_developed_decel_m_s2"] = ((0.8 * v0) ** 2 - (0.1 * v0) ** 2) / (
            2.0 * (se - sb))
    t_half_g = _crossing(t[i0:], run.decel_m_s2[i0:], 0.5 * G_M_S2)
    out["time_to_decel_s"] = None if t_half_g is None else t_half_g - onset_s
    for axle, slip in (("front", run.slip_front), ("rear", run.slip_rear)):
        lock = np.flatnonzero((slip >= LOCK_SLIP) & (v > 1.0))
        out[f"wheel_lock_{axle}_s"] = float(t[lock[0]]) if lock.size else None
        out[f"wheel_lock_{axle}_pressure_mpa"] = (float(run.pressure_mpa[lock[0]])
                                                  if lock.size else None)
    return out
