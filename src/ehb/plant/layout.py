"""The kernel's flat arrays: which slot holds what, each table written once.

The compiled kernel (``ehb.plant.kernel``) works on three flat float arrays:

* ``P``, the packed parameters (:class:`Param`): each member also says how its
  value follows from a :class:`~ehb.params.PlantParams` (``Param.X.of(params)``),
  so ``pack_params`` is a loop over this table;
* ``X``, the state (:class:`State`), SI units;
* ``out``, one row per tick (:class:`Output`), SI units; ``PlantTrace`` turns
  it into the library's units.

Slot numbers are the members' positions, counted by the enum itself: adding a
parameter, a state or an output is one line here, and ``N_P``, ``N_S``, ``N_O``
follow. Members are ``IntEnum``\\ s, so numba folds them into constants.

Symbols (eqs 1-8): ``Vs`` supply voltage, ``Rm`` armature resistance, ``Cemf``
back-EMF constant, ``kf``/``Tc``/``Tb`` viscous, Coulomb and breakaway
friction, ``Jm`` inertia, ``D`` pump displacement, ``eta`` mechanical
efficiency, ``RT``/``RH`` tube and hose resistance, ``Ch``/``Cw`` hose and
wheel compliance, ``Kv`` orifice coefficient, ``theta`` orifice exponent,
``tauc`` coil time constant, ``h`` substep.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum, auto, member
from typing import Any

from ehb.params import PlantParams


class _Slots(IntEnum):
    """Slots numbered 0, 1, 2, ... in the order they are written."""

    @staticmethod
    def _generate_next_value_(name: str, start: int, count: int,
                              last_values: list[Any]) -> int:
        return count


class _Packed(IntEnum):
    """A parameter slot numbered by its position that knows how to fill itself."""

    of: Callable[[PlantParams], float]

    def __new__(cls, of: Callable[[PlantParams], float]) -> _Packed:
        index = len(cls.__members__)
        slot = int.__new__(cls, index)
        slot._value_ = index
        slot.of = of
        return slot


class Param(_Packed):
    """Packed parameters ``P``: slot, and its value from ``PlantParams`` (SI)."""

    VS = member(lambda p: p.motor.supply_voltage_v)
    RM = member(lambda p: p.motor.resistance_ohm)
    CE = member(lambda p: p.motor.emf_constant_vs)
    KF = member(lambda p: p.motor.viscous_friction_nms)
    TC = member(lambda p: p.motor.coulomb_friction_nm)
    TB = member(lambda p: p.motor.breakaway_torque_nm)
    JM = member(lambda p: p.motor.inertia_kgm2)
    D = member(lambda p: p.pump.displacement_m3_per_rad)
    ETA = member(lambda p: p.pump.mech_efficiency)
    KPL = member(lambda p: p.pump.leak_m3_per_s_pa)
    RT = member(lambda p: p.line.tube_resistance_pa_s_per_m3)
    RH = member(lambda p: p.line.hose_resistance_pa_s_per_m3)
    CH = member(lambda p: p.line.hose_compliance_m3_per_pa)
    CW = member(lambda p: p.wheel.volume_m3 / p.wheel.bulk_modulus_pa)
    KLW = member(lambda p: p.wheel.leak_m3_per_s_pa)
    PVNL = member(lambda p: float(p.wheel.pv_nonlinear))
    VSOFT = member(lambda p: p.wheel.pv_soft_volume_m3)
    PSOFT = member(lambda p: p.wheel.pv_soft_pressure_pa)
    KV = member(lambda p: p.valve.discharge_coeff * p.valve.orifice_area_m2)
    THETA = member(lambda p: p.valve.exponent)
    TAUC = member(lambda p: p.valve.coil_time_constant_s)
    IPULL = member(lambda p: p.valve.pull_in_current)
    IDROP = member(lambda p: p.valve.drop_out_current)
    TOPEN = member(lambda p: p.valve.open_stroke_s)
    TCLOSE = member(lambda p: p.valve.close_stroke_s)
    PCOIL = member(lambda p: p.motor.supply_voltage_v * p.valve.coil_current_a)
    H = member(lambda p: p.substep_s)
    NSUB = member(lambda p: p.solver.substeps)
    NPERIOD = member(lambda p: round(1.0 / p.valve.pwm_frequency_hz / p.substep_s))
    # delays are resolved to whole substeps
    NDQ = member(lambda p: round((p.line.tube_delay_s + p.wheel.gap_delay_s) / p.substep_s))
    NDX = member(lambda p: round(p.line.tube_delay_s / p.substep_s))
    QUAD = member(lambda p: float(p.motor.drive_quadrants))


#: slots that fix the time grid, the delay buffers and the PWM carrier
#: (``Plant.retune`` may not change them)
GRID = (Param.H, Param.NSUB, Param.NPERIOD, Param.NDQ, Param.NDX)


class State(_Slots):
    """State ``X`` (SI): speed, pressures, coil, armature, carrier, buffers, energies."""

    W = auto()        # motor speed w (rad/s)
    PH = auto()       # hose-node pressure pH (Pa)
    Y = auto()        # wheel-cylinder pressure y (Pa)
    I = auto()        # noqa: E741 - coil current, relative to its full value
    X = auto()        # armature lift x in [0, 1]
    STUCK = auto()    # 1 while the rotor sticks at w = 0
    DUTY = auto()     # valve duty latched at the carrier period start
    KC = auto()       # substep within the carrier period
    EMOT = auto()     # motor electrical energy since reset (J)
    EVAL = auto()     # valve coil electrical energy since reset (J)
    WHYD = auto()     # pump hydraulic work since reset (J)
    IQ = auto()       # write position of the pump-flow delay buffer
    IX = auto()       # write position of the armature delay buffer
    ENG = auto()      # 1 while the armature is engaged (hysteresis)
    ZQ = auto()       # zero flows pushed into the pump-flow delay buffer in a row (capped)
    ZX = auto()       # zero lifts pushed into the armature delay buffer in a row (capped)


class Output(_Slots):
    """Output row of one tick (SI): end-of-tick states, tick means of the rest."""

    Y = auto()        # wheel-cylinder pressure (Pa)
    PH = auto()       # hose-node pressure (Pa)
    W = auto()        # motor speed (rad/s)
    IM = auto()       # motor current, tick mean (A)
    PMOT = auto()     # motor electrical power, tick mean (W)
    PVAL = auto()     # valve coil power, tick mean (W)
    X = auto()        # armature lift
    QP = auto()       # pump delivery, tick mean (m^3/s)


N_P = len(Param)
N_S = len(State)
N_O = len(Output)
