"""The plant's continuous-time equations, for reference solvers and linearisation.

This is the model a user would hand to ``scipy.integrate.solve_ivp``: the motor,
pump, hose node and wheel cylinder of eqs 1-7 with the valve opening ``x`` held
constant (the PWM averaged, as eq 6 does) and the transport delays left out,
since ``solve_ivp`` has none. State ``[w, pH, y]`` in rad/s and Pa.

``linearise`` gives the Jacobian of the pressurising stage (motor running, valve
closed) and so the plant's continuous poles, which identification then finds
at 10 ms as the ARX poles of eq 17 (docs/model.md §8, §11).
"""

from __future__ import annotations

import math

import numpy as np

from ehb.params import PlantParams


def rhs(t: float, s: np.ndarray, motor_pwm: float, valve_open: float,
        params: PlantParams) -> np.ndarray:
    """Time derivative of ``s = [w, pH, y]`` (eqs 1-7, no delays)."""
    m, pu, ln, wh, v = params.motor, params.pump, params.line, params.wheel, params.valve
    w, pH, y = float(s[0]), float(s[1]), float(s[2])
    V = m.supply_voltage_v * motor_pwm
    # pump node: pTi = pH + RT*q, q = D*w - kleak*pTi   (eqs 2-3)
    pTi = (pH + ln.tube_resistance_pa_s_per_m3 * pu.displacement_m3_per_rad * w) / (
        1.0 + ln.tube_resistance_pa_s_per_m3 * pu.leak_m3_per_s_pa)
    q = pu.displacement_m3_per_rad * w - pu.leak_m3_per_s_pa * pTi
    if q < 0.0:
        q, pTi = 0.0, pH
    Tload = pu.displacement_m3_per_rad * pTi / pu.mech_efficiency
    Im = (V - m.emf_constant_vs * w) / m.resistance_ohm
    if m.drive_quadrants == 1:
        Im = max(0.0, Im)
    drive = m.emf_constant_vs * Im
    if w <= 0.0 and drive <= m.breakaway_torque_nm + Tload:
        dw = 0.0                                         # stuck (static friction)
    else:
        # Jm dw/dt = Cemf*Im - kfric*w - Tc - Tload   (eq 1)
        dw = (drive - m.viscous_friction_nms * w - m.coulomb_friction_nm - Tload) / m.inertia_kgm2
        if w <= 0.0:
            dw = max(dw, 0.0)
    q_hw = (pH - y) / ln.hose_resistance_pa_s_per_m3
    q_v = v.discharge_coeff * v.orifice_area_m2 * valve_open * max(pH, 0.0) ** v.exponent
    dpH = (q - q_hw - q_v) / ln.hose_compliance_m3_per_pa
    Cw = wh.volume_m3 / wh.bulk_modulus_pa
    if wh.pv_nonlinear:
        Cw += wh.pv_soft_volume_m3 / wh.pv_soft_pressure_pa * math.exp(-y / wh.pv_soft_pressure_pa)
    dy = (q_hw - wh.leak_m3_per_s_pa * y) / Cw
    return np.array([dw, dpH, dy])


def linearise(params: PlantParams, motor_pwm: float = 0.8,
              pressure_pa: float = 4e6) -> np.ndarray:
    """Jacobian of ``rhs`` at a running operating point (central differences)."""
    # the speed at which the motor balances the pump load at this pressure
    m, pu = params.motor, params.pump
    bm = m.viscous_friction_nms + m.emf_constant_vs ** 2 / m.resistance_ohm
    torque = m.emf_constant_vs * m.supply_voltage_v * motor_pwm / m.resistance_ohm
    load = m.coulomb_friction_nm + pu.displacement_m3_per_rad * pressure_pa / pu.mech_efficiency
    w0 = (torque - load) / bm
    if w0 <= 0.0:
        raise ValueError(f"the motor does not run at PWM {motor_pwm} against {pressure_pa:g} Pa")
    s0 = np.array([w0, pressure_pa, pressure_pa])
    scale = np.array([1.0, 1e3, 1e3])
    J = np.empty((3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = scale[j]
        J[:, j] = (rhs(0.0, s0 + d, motor_pwm, 0.0, params)
                   - rhs(0.0, s0 - d, motor_pwm, 0.0, params)) / (2 * scale[j])
    return J


def continuous_poles(params: PlantParams) -> np.ndarray:
    """Eigenvalues of the linearised pressurising stage (1/s), slowest first."""
    ev = np.linalg.eigvals(linearise(params))
    return ev[np.argsort(-ev.real)]
