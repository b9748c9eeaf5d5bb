"""Detector thresholds of the fault supervisor, derived from the data sheet and the
identification (:class:`MonitorSettings`), and the motor data its current model steps
(:class:`MotorData`). What each threshold is for: ``ehb.faults.monitor``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import erf

from ehb.lti import ARXModel
from ehb.params import PlantParams
from ehb.plant import motor_constants, motor_step

#: per-sample false-alarm probability the stuck detector is sized for
STUCK_FALSE_ALARM = 1e-6
#: the supply detector: below this fraction of the supply the models were identified at
#: (9.6 V on a 12 V unit), the motor no longer is the one eq 17 describes
UNDERVOLTAGE_FRACTION = 0.8
#: the step of a reading on the bench's bus (``UnitStatus.WheelPressure``, 0.001 MPa): the
#: supervisor's own stuck check counts equal readings of at least that step
READING_STEP_MPA = 0.001
#: control periods in the window residual and the release check (the 30 ms target)
WINDOW = 3


#: where the sensor's step is this small against its noise, the sum over steps is an
#: integral: ``sum_j P_j^n = r^(n-1) / ((2 pi)^((n-1)/2) sqrt(n))``, ``r = res/sigma``
#: (its relative error is about ``n r^2 / 24``)
FINE_STEP = 0.02


def equal_run_probabilities(noise_mpa: float, resolution_mpa: float, n_max: int = 200,
                            offset_steps: int = 16) -> np.ndarray:
    """``p[n]``, n = 0..n_max: the probability that ``n`` independent readings of one
    pressure all land in the same quantisation step, ``sum_j P_j^n`` (``P_j`` the
    Gaussian noise's mass in step ``j``), the largest over ``offset_steps`` positions
    of the pressure within a step."""
    n = np.arange(n_max + 1, dtype=float)
    if noise_mpa <= 0.0:
        return np.ones_like(n)                      # a reading that never moves
    if resolution_mpa <= 0.0:
        return np.where(n > 1, 0.0, 1.0)            # no two readings alike
    r = resolution_mpa / noise_mpa
    if r < FINE_STEP:
        m = np.maximum(n, 1.0)
        return np.where(n < 2, 1.0, r ** (m - 1) / ((2 * math.pi) ** ((m - 1) / 2) * np.sqrt(m)))
    span = math.ceil(10.0 / r) + 1
    j = np.arange(-span, span + 1)[None, :]
    mu = (np.arange(offset_steps) / offset_steps)[:, None]     # in steps
    z = resolution_mpa / (noise_mpa * math.sqrt(2.0))
    P = 0.5 * (erf((j + 0.5 - mu) * z) - erf((j - 0.5 - mu) * z))
    out = np.ones_like(n)
    Pn = P.copy()
    for k in range(2, n_max + 1):
        Pn *= P
        out[k] = float(Pn.sum(axis=1).max())
    return out


def equal_run_probability(n: int, noise_mpa: float, resolution_mpa: float) -> float:
    """``equal_run_probabilities(...)[n]``."""
    return float(equal_run_probabilities(noise_mpa, resolution_mpa, max(n, 2))[n])


def least_equal_run(noise_mpa: float, resolution_mpa: float, budget: float,
                    n_max: int = 200) -> int:
    """The least ``n`` >= 2 with ``equal_run_probability(n) < budget``; 0 if none up to
    ``n_max`` (a sensor that hardly moves between steps: no stuck check)."""
    p = equal_run_probabilities(noise_mpa, resolution_mpa, n_max)
    hit = np.nonzero(p[2:] < budget)[0]
    return int(hit[0]) + 2 if hit.size else 0


@dataclass(frozen=True)
class MotorData:
    """The motor and pump data the current model steps (docs/model.md §2-3)."""

    resistance_ohm: float
    emf_constant_vs: float
    inertia_kgm2: float
    viscous_friction_nms: float
    coulomb_friction_nm: float
    breakaway_torque_nm: float
    supply_voltage_v: float
    load_nm_per_mpa: float
    drive_quadrants: int
    tick_s: float
    ticks_per_period: int

    @classmethod
    def of(cls, params: PlantParams, period_s: float) -> MotorData:
        m = params.motor
        tick = params.solver.plant_dt_s
        return cls(m.resistance_ohm, m.emf_constant_vs, m.inertia_kgm2,
                   m.viscous_friction_nms, m.coulomb_friction_nm, m.breakaway_torque_nm,
                   m.supply_voltage_v,
                   params.pump.displacement_m3_per_rad * 1e6 / params.pump.mech_efficiency,
                   int(m.drive_quadrants), tick, max(1, round(period_s / tick)))

    def advance(self, w: float, duty: float, pressure_mpa: float,
                supply_v: float | None = None) -> tuple[float, float]:
        """The rotor speed (rad/s) after one control period at ``duty`` against the pump
        load of ``pressure_mpa``, and the current (A) of its last tick: the plant's own
        motor step (``ehb.plant.motor_step``, eq 1) once per plant tick, a rotor at
        rest stuck until it breaks loose; ``supply_v``: the supply the unit reports
        (default: the data sheet's)."""
        R, ce = self.resistance_ohm, self.emf_constant_vs
        v = duty * (self.supply_voltage_v if supply_v is None else supply_v)
        load = self.load_nm_per_mpa * max(pressure_mpa, 0.0)
        constants = motor_constants(v, R, ce, self.viscous_friction_nms,
                                    self.coulomb_friction_nm, self.breakaway_torque_nm,
                                    self.inertia_kgm2, self.tick_s)
        two_q = self.drive_quadrants == 2
        stuck = w <= 0.0
        current = 0.0
        for _ in range(self.ticks_per_period):
            w, stuck, current = motor_step(w, stuck, load, constants, two_q)
        return w, current

    def near_breakaway(self, duty: float, pressure_mpa: float) -> bool:
        """Whether ``duty``'s stall torque lies within 25 % of breakaway plus pump load."""
        need = self.breakaway_torque_nm + self.load_nm_per_mpa * max(pressure_mpa, 0.0)
        stall = self.emf_constant_vs * duty * self.supply_voltage_v / self.resistance_ohm
        return 0.75 * need < stall < 1.25 * need


@dataclass(frozen=True)
class MonitorSettings:
    """Detector thresholds (module notes); ``derive`` computes them from data."""

    full_scale_mpa: float
    rise_mpa_s: float
    fall_per_s: float
    fall_exponent: float
    noise_mpa: float
    n_stuck: int
    residual_mpa: float
    window: int
    window_residual_mpa: float
    valve_delay: int
    valve_b_per_period: float
    soft_ratio: float
    soft_pressure_mpa: float
    valve_quiet: int
    breakaway_duty: float
    running_current_a: float
    stall_current_per_duty_a: float
    load_current_per_mpa_a: float
    breakaway_current_a: float
    n_spin: int
    undervoltage_v: float = 0.0
    motor: MotorData | None = None
    fallback_after_s: float = 0.1
    #: equal samples in a row, at the sensor's own rate, that make the unit's count a
    #: stuck sensor (0: off); sized for ``STUCK_FALSE_ALARM`` per control period
    n_stuck_samples: int = 0

    def __post_init__(self) -> None:
        for name in ("full_scale_mpa", "rise_mpa_s", "residual_mpa"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"monitor {name} must be > 0, got {v!r}")
        if not (math.isfinite(self.fallback_after_s) and self.fallback_after_s >= 0):
            raise ValueError(f"monitor fallback_after_s must be >= 0 s, got "
                             f"{self.fallback_after_s!r}")
        if self.n_stuck < 0 or self.n_stuck_samples < 0 or self.valve_quiet < 1:
            raise ValueError("monitor n_stuck and n_stuck_samples must be >= 0 (0: off) and "
                             "valve_quiet >= 1")

    @classmethod
    def derive(cls, params: PlantParams, motor_model: ARXModel, valve_model: ARXModel,
               model_rms_mpa: float, window_rms_mpa: float, window: int = WINDOW,
               fallback_after_s: float = 0.1) -> MonitorSettings:
        """Thresholds from the sensor, motor and valve data and the identified model's fit."""
        s, m = params.sensor, params.motor
        C = params.wheel.volume_m3 / params.wheel.bulk_modulus_pa \
            + params.line.hose_compliance_m3_per_pa
        # fastest rise: the pump at the no-load speed Vs/Cemf into the compliances (eqs 2, 5)
        rise = params.pump.displacement_m3_per_rad * (m.supply_voltage_v / m.emf_constant_vs) \
            / C * 1e-6
        # fastest fall: d ln y/dt = -(Cv av / C) y^(theta - 1), valve fully open (eq 39)
        kv = params.valve.discharge_coeff * params.valve.orifice_area_m2
        sigma = math.hypot(s.pressure_noise_mpa, s.pressure_resolution_mpa / math.sqrt(12.0))
        # the stuck checks: the least number of equal readings in a row that a healthy
        # sensor gives with a probability below the budget (0: none does, the check is
        # off); the unit's count has one chance per sample, so the control period's
        # budget is shared among its samples
        per_period = max(1.0, s.pressure_rate_hz * motor_model.ts_s)
        # the control samples: what crosses the bench's bus is rounded to its step too,
        # and a sensor slower than the control period is seen several times per sample
        held = max(1, round(1.0 / (s.pressure_rate_hz * motor_model.ts_s)))
        n_run = least_equal_run(s.pressure_noise_mpa,
                                max(s.pressure_resolution_mpa, READING_STEP_MPA),
                                STUCK_FALSE_ALARM)
        n_stuck = 0 if n_run == 0 else 1 + (n_run - 1) * held
        n_stuck_samples = least_equal_run(s.pressure_noise_mpa, s.pressure_resolution_mpa,
                                          STUCK_FALSE_ALARM / per_period)
        # mechanical time constant Jm / (kf + Cemf^2/Rm)     (eq 1, docs/model.md §2)
        tau_m = m.inertia_kgm2 / (m.viscous_friction_nms + m.emf_constant_vs ** 2
                                  / m.resistance_ohm)
        a = motor_model.a
        residual = 6.0 * math.sqrt(sigma ** 2 * (1.0 + float(np.sum(a ** 2)))
                                   + model_rms_mpa ** 2)
        # the window sum of one-step residuals is sum_i A(q) y(k-i) - ...: its noise has
        # the coefficients conv(ones(W), A)
        c = np.convolve(np.ones(window), motor_model.A())
        window_res = 6.0 * math.sqrt(sigma ** 2 * float(np.sum(c ** 2)) + window_rms_mpa ** 2)
        # eq 18 at the controller's period: per-period coefficient and delay in periods
        ratio = round(valve_model.ts_s / motor_model.ts_s)
        valve_b = float(valve_model.b[0]) / ratio
        valve_delay = (valve_model.delay_samples + 1) * ratio - 1
        return cls(full_scale_mpa=s.pressure_range_mpa, rise_mpa_s=rise,
                   fall_per_s=kv / C * 1e6 ** (params.valve.exponent - 1.0),
                   fall_exponent=params.valve.exponent, noise_mpa=sigma, n_stuck=n_stuck,
                   residual_mpa=residual, window=window, window_residual_mpa=window_res,
                   valve_delay=valve_delay, valve_b_per_period=valve_b,
                   soft_ratio=(params.wheel.pv_soft_volume_m3 / params.wheel.pv_soft_pressure_pa
                               / C if params.wheel.pv_nonlinear else 0.0),
                   soft_pressure_mpa=params.wheel.pv_soft_pressure_pa * 1e-6,
                   valve_quiet=valve_delay + 1,
                   breakaway_duty=m.breakaway_torque_nm * m.resistance_ohm
                   / (m.emf_constant_vs * m.supply_voltage_v),
                   running_current_a=m.coulomb_friction_nm / m.emf_constant_vs,
                   stall_current_per_duty_a=m.supply_voltage_v / m.resistance_ohm,
                   load_current_per_mpa_a=params.pump.displacement_m3_per_rad * 1e6
                   / (params.pump.mech_efficiency * m.emf_constant_vs),
                   breakaway_current_a=max(m.breakaway_torque_nm, m.coulomb_friction_nm)
                   / m.emf_constant_vs,
                   n_spin=max(2, math.ceil(tau_m * math.log(2.0) / motor_model.ts_s)),
                   undervoltage_v=UNDERVOLTAGE_FRACTION * m.supply_voltage_v,
                   motor=MotorData.of(params, motor_model.ts_s),
                   n_stuck_samples=n_stuck_samples,
                   fallback_after_s=fallback_after_s)
