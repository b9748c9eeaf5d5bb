"""The nonlinear EHB plant as a stepping object (eqs 1-8).

Symbols: ``um`` motor PWM and ``uv`` valve PWM duty (both in [0, 1]), ``y``
wheel-cylinder pressure, ``pH`` hose-node pressure, ``w`` motor speed.

The plant sees only PWM commands and knows nothing of controllers. ``step``
advances one plant tick; ``advance`` advances many ticks at constant commands in
one compiled call, which is what the multi-rate loop uses between controller
ticks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.params import PlantParams
from ehb.plant import kernel as K


@dataclass(frozen=True)
class PlantChunk:
    """Plant outputs for consecutive ticks, all 1-D arrays of equal length.

    Pressures in MPa, speed in rad/s, current in A, power in W; ``valve_position``
    is the armature lift in [0, 1]; ``pump_flow_cm3_s`` the pump's delivery.
    """

    pressure_mpa: np.ndarray
    hose_pressure_mpa: np.ndarray
    motor_speed_rad_s: np.ndarray
    motor_current_a: np.ndarray
    motor_power_w: np.ndarray
    valve_power_w: np.ndarray
    valve_position: np.ndarray
    pump_flow_cm3_s: np.ndarray


def _check_pwm(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:  # also false for NaN
        raise ValueError(f"{name} must be a duty in [0, 1], got {value!r}")
    return value


def pack_params(params: PlantParams) -> np.ndarray:
    """The parameter set as the kernel's flat array (see ``kernel.P_*``)."""
    m, pu, ln, wh, v, so = (params.motor, params.pump, params.line, params.wheel,
                            params.valve, params.solver)
    h = params.substep_s
    P = np.zeros(K.N_P)
    P[K.P_VS] = m.supply_voltage_v
    P[K.P_RM] = m.resistance_ohm
    P[K.P_CE] = m.emf_constant_vs
    P[K.P_KF] = m.viscous_friction_nms
    P[K.P_TC] = m.coulomb_friction_nm
    P[K.P_TB] = m.breakaway_torque_nm
    P[K.P_JM] = m.inertia_kgm2
    P[K.P_D] = pu.displacement_m3_per_rad
    P[K.P_ETA] = pu.mech_efficiency
    P[K.P_KPL] = pu.leak_m3_per_s_pa
    P[K.P_RT] = ln.tube_resistance_pa_s_per_m3
    P[K.P_RH] = ln.hose_resistance_pa_s_per_m3
    P[K.P_CH] = ln.hose_compliance_m3_per_pa
    P[K.P_CW] = wh.volume_m3 / wh.bulk_modulus_pa
    P[K.P_KLW] = wh.leak_m3_per_s_pa
    P[K.P_PVNL] = float(wh.pv_nonlinear)
    P[K.P_VSOFT] = wh.pv_soft_volume_m3
    P[K.P_PSOFT] = wh.pv_soft_pressure_pa
    P[K.P_KV] = v.discharge_coeff * v.orifice_area_m2
    P[K.P_THETA] = v.exponent
    P[K.P_TAUC] = v.coil_time_constant_s
    P[K.P_IPULL] = v.pull_in_current
    P[K.P_IDROP] = v.drop_out_current
    P[K.P_TOPEN] = v.open_stroke_s
    P[K.P_TCLOSE] = v.close_stroke_s
    P[K.P_PCOIL] = m.supply_voltage_v * v.coil_current_a
    P[K.P_H] = h
    P[K.P_NSUB] = so.substeps
    P[K.P_NPERIOD] = round(1.0 / v.pwm_frequency_hz / h)
    # delays are resolved to whole substeps
    P[K.P_NDQ] = round((ln.tube_delay_s + wh.gap_delay_s) / h)
    P[K.P_NDX] = round(ln.tube_delay_s / h)
    P[K.P_QUAD] = float(m.drive_quadrants)
    return P


class Plant:
    """The motor-pump EHB with reducing valve 6, four wheels as one pressure.

    Parameters
    ----------
    params : PlantParams
        The physical parameter set (defaults: the calibrated passenger car).
    compiled : bool
        Use the numba-compiled kernel when available (default); ``False`` runs
        the same code as plain Python, for checking the two agree.

    Examples
    --------
    >>> plant = Plant()
    >>> plant.reset()
    >>> chunk = plant.advance(motor_pwm=1.0, valve_pwm=0.0, n_ticks=300)
    >>> bool(chunk.pressure_mpa[-1] > 5.0)
    True
    """

    def __init__(self, params: PlantParams | None = None, *, compiled: bool = True) -> None:
        self.params = params if params is not None else PlantParams()
        self.dt_s = self.params.solver.plant_dt_s
        self._P = pack_params(self.params)
        self._kernel = K.advance if compiled else K.advance_py
        self.X = np.zeros(K.N_S)
        self._bufq = np.zeros(max(1, int(self._P[K.P_NDQ])))
        self._bufx = np.zeros(max(1, int(self._P[K.P_NDX])))
        self.reset()

    def reset(self, pressure_mpa: float = 0.0) -> None:
        """Motor at rest, valve closed, both pressures at ``pressure_mpa``."""
        if not 0.0 <= pressure_mpa <= 50.0:
            raise ValueError(f"initial pressure must lie in [0, 50] MPa, got {pressure_mpa!r}")
        self.X[:] = 0.0
        self.X[K.S_PH] = self.X[K.S_Y] = pressure_mpa * 1e6
        self.X[K.S_STUCK] = 1.0
        self._bufq[:] = 0.0
        self._bufx[:] = 0.0

    def retune(self, params: PlantParams) -> None:
        """Swap in new parameter values mid-run, keeping the state (drift studies).

        The time grid, the delays and the PWM carrier must stay as they are.
        """
        new = pack_params(params)
        fixed = (K.P_H, K.P_NSUB, K.P_NPERIOD, K.P_NDQ, K.P_NDX)
        if any(new[i] != self._P[i] for i in fixed):
            raise ValueError("retune cannot change the time step, substeps, delays or the "
                             "valve PWM frequency; build a new Plant for that")
        self.params = params
        self._P = new

    # -- stepping -------------------------------------------------------------
    def advance_into(self, motor_pwm: float, valve_pwm: float, n_ticks: int,
                     out: np.ndarray, row0: int) -> None:
        """Advance ``n_ticks`` ticks writing raw kernel outputs into ``out`` rows.

        The fast path for loops that keep one output buffer (``kernel.O_*``
        columns, SI units).
        """
        um = _check_pwm("motor_pwm", motor_pwm)
        uv = _check_pwm("valve_pwm", valve_pwm)
        if n_ticks < 0 or row0 < 0 or row0 + n_ticks > out.shape[0]:
            raise ValueError(f"rows {row0}..{row0 + n_ticks} do not fit the output buffer")
        self._kernel(self._P, self.X, self._bufq, self._bufx, um, uv, n_ticks, out, row0)

    def advance(self, motor_pwm: float, valve_pwm: float, n_ticks: int = 1) -> PlantChunk:
        """Advance ``n_ticks`` plant ticks at constant commands."""
        out = K.empty_outputs(n_ticks)
        self.advance_into(motor_pwm, valve_pwm, n_ticks, out, 0)
        return chunk_from_raw(out)

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantChunk:
        """Advance one plant tick."""
        return self.advance(motor_pwm, valve_pwm, 1)

    # -- read-outs ------------------------------------------------------------
    @property
    def pressure_mpa(self) -> float:
        """True wheel-cylinder pressure (MPa)."""
        return float(self.X[K.S_Y] * 1e-6)

    @property
    def motor_energy_j(self) -> float:
        """Electrical energy drawn by the motor since reset (J)."""
        return float(self.X[K.S_EMOT])

    @property
    def valve_energy_j(self) -> float:
        """Electrical energy drawn by the valve coil since reset (J)."""
        return float(self.X[K.S_EVAL])

    @property
    def hydraulic_work_j(self) -> float:
        """Hydraulic work delivered by the pump since reset, integral of pTi*q (J)."""
        return float(self.X[K.S_WHYD])

    def stored_energy_j(self) -> float:
        """Energy stored in the compliances now (J), for the linear P-V law."""
        Ch = self.params.line.hose_compliance_m3_per_pa
        Cw = self._P[K.P_CW]
        return float(0.5 * Ch * self.X[K.S_PH] ** 2 + 0.5 * Cw * self.X[K.S_Y] ** 2)


def chunk_from_raw(out: np.ndarray) -> PlantChunk:
    """Convert kernel output rows (SI) to a :class:`PlantChunk`."""
    return PlantChunk(
        pressure_mpa=out[:, K.O_Y] * 1e-6,
        hose_pressure_mpa=out[:, K.O_PH] * 1e-6,
        motor_speed_rad_s=out[:, K.O_W].copy(),
        motor_current_a=out[:, K.O_IM].copy(),
        motor_power_w=out[:, K.O_PMOT].copy(),
        valve_power_w=out[:, K.O_PVAL].copy(),
        valve_position=out[:, K.O_X].copy(),
        pump_flow_cm3_s=out[:, K.O_QP] * 1e6,
    )
