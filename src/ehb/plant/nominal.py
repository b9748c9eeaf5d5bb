"""Nominal Hammerstein maps of the built-in plant, from its own parameters.

These are what a designer knows from the data sheets: the motor's dead zone from
its friction torques, and the valve's effective opening per PWM duty from the
solenoid model run over a few carrier periods. Identification (``ehb.ident``)
estimates the same maps from open-loop tests instead, as the paper does.
"""

from __future__ import annotations

import numpy as np

from ehb.maps import InputMap
from ehb.params import PlantParams
from ehb.plant.model import Plant
from ehb.plant.trace import PlantTrace


def motor_map(params: PlantParams) -> InputMap:
    """``u = f(v)`` for the motor: the torque left after Coulomb friction.

    Moving, the motor's torque is ``Cemf*Vs*v/Rm - Tc``, linear in ``v`` from the
    Coulomb point ``vc``; it does not start below the breakaway point ``vb``.
    """
    m = params.motor
    full = m.emf_constant_vs * m.supply_voltage_v / m.resistance_ohm
    vc = m.coulomb_friction_nm / full
    vb = max(vc, m.breakaway_torque_nm / full)
    if vb >= 1.0:
        raise ValueError("the motor cannot overcome its breakaway torque at full PWM")
    ub = (vb - vc) / (1.0 - vc)
    v = np.array([0.0, vb, 1.0]) if ub == 0.0 else np.array([0.0, vb - 1e-9, vb, 1.0])
    u = np.array([0.0, 0.0, 1.0]) if ub == 0.0 else np.array([0.0, 0.0, ub, 1.0])
    return InputMap(v, u, name="motor map")


def valve_open_fraction(params: PlantParams, duties: np.ndarray, periods: int = 4) -> np.ndarray:
    """Mean armature lift over whole carrier periods at each PWM duty."""
    h = params.substep_s
    fine = Plant(params.replace(solver={"plant_dt_s": h, "substeps": 1}))
    n_period = round(1.0 / params.valve.pwm_frequency_hz / h)
    trace = PlantTrace(n_period * periods)
    frac = np.empty(len(duties))
    for j, d in enumerate(duties):
        fine.reset(pressure_mpa=1.0)
        fine.advance_into(0.0, float(d), n_period * periods, trace, 0)
        frac[j] = trace.valve_position[n_period:].mean()   # skip the first period's transient
    return frac


def valve_map(params: PlantParams, n: int = 101) -> InputMap:
    """``u = f(v)`` for valve 6: opening relative to full duty (Figure 6b).

    The armature's lift follows its coil alone (eq 6: no hydraulic force acts
    on it), so the map depends on the valve's and the solver's values only, and
    parameter sets that share those share one map (cached): a sweep over the
    hydraulics or the motor works it out once.
    """
    return _valve_map(params.valve, params.solver, n, params)


#: valve maps by (valve, solver, n): the values they depend on
_VALVE_MAPS: dict[tuple[object, object, int], InputMap] = {}


def _valve_map(valve: object, solver: object, n: int, params: PlantParams) -> InputMap:
    key = (valve, solver, n)
    found = _VALVE_MAPS.get(key)
    if found is None:
        if len(_VALVE_MAPS) >= 64:          # a sweep over the valve: memory stays flat
            _VALVE_MAPS.clear()
        found = _VALVE_MAPS[key] = _compute_valve_map(params, n)
    return found


def _compute_valve_map(params: PlantParams, n: int) -> InputMap:
    duties = np.linspace(0.0, 1.0, n)
    frac = valve_open_fraction(params, duties)
    u = np.maximum.accumulate(frac / frac[-1])
    u[u < 1e-6] = 0.0
    u[u > 1.0 - 1e-6] = 1.0
    return InputMap(duties, u, name="valve map")
