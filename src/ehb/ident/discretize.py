"""Continuous stage models (eqs 10-12) and their zero-order-hold ARX forms.

The pressurising stage reduced to its two slow states (motor speed and the
pressure of hose and wheels together, the hose resistance neglected):

    Jm dw/dt = -(kfric + Cemf^2/Rm) w - (D/eta) y + Ku u        (eq 1-2)
    C  dy/dt = D w - kleak y                                     (eq 4-5, 7)

with ``C = Hh + Vw/beta``, ``kleak`` pump plus wheel leakage and ``Ku`` the
motor torque per unit of linearised input. Eliminating ``w`` gives eq 10,
``Y(s)/U(s) = b0 / (a0 s^2 + a1 s + a2)``. ``zoh_arx`` discretises a continuous
transfer function with a zero-order hold (scipy ``cont2discrete``) and an
input delay of whole samples into an :class:`ARXModel`.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ehb.ident.arx import ARXModel
from ehb.params import PlantParams


def pressurize_tf(params: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of eq 10 in MPa per unit of linearised motor input."""
    m, pu, ln, wh = params.motor, params.pump, params.line, params.wheel
    full = m.emf_constant_vs * m.supply_voltage_v / m.resistance_ohm   # N m at PWM 1
    Ku = full - m.coulomb_friction_nm          # torque per unit u = (v - vc)/(1 - vc)
    bm = m.viscous_friction_nms + m.emf_constant_vs ** 2 / m.resistance_ohm
    C = ln.hose_compliance_m3_per_pa + wh.volume_m3 / wh.bulk_modulus_pa
    kl = pu.leak_m3_per_s_pa + wh.leak_m3_per_s_pa
    D, eta, Jm = pu.displacement_m3_per_rad, pu.mech_efficiency, m.inertia_kgm2
    # b0 / (a0 s^2 + a1 s + a2), eq 10
    a0, a1, a2 = Jm * C, bm * C + Jm * kl, bm * kl + D * D / eta
    b0 = D * Ku * 1e-6
    return np.array([b0]), np.array([a0, a1, a2])


def zoh_arx(num: np.ndarray, den: np.ndarray, ts_s: float, delay_samples: int = 0) -> ARXModel:
    """Zero-order-hold discretisation of ``num/den`` as an ARX model (eqs 11-14)."""
    numd, dend, _ = signal.cont2discrete((np.asarray(num, float), np.asarray(den, float)),
                                         ts_s, method="zoh")
    numd = np.trim_zeros(np.atleast_1d(np.squeeze(numd)), "f")
    model = ARXModel.from_tf(numd, np.asarray(dend, dtype=float), ts_s)
    return ARXModel(model.a, model.b, model.delay_samples + delay_samples, ts_s)
