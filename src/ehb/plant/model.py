"""The nonlinear EHB plant as a stepping object (eqs 1-8).

Symbols: ``um`` motor PWM and ``uv`` valve PWM duty (both in [0, 1]), ``y``
wheel-cylinder pressure, ``pH`` hose-node pressure, ``w`` motor speed.

The plant sees only PWM commands and knows nothing of controllers.
``advance_into`` advances many ticks at constant commands in one compiled call,
filling rows of a preallocated :class:`~ehb.plant.trace.PlantTrace` (what the
multi-rate loop uses between controller ticks); ``advance`` and ``step`` return
a frozen :class:`~ehb.plant.trace.PlantChunk` instead. State and parameters are
SI inside; everything handed out is in the library's units (MPa).
"""

from __future__ import annotations

import numpy as np

from ehb.params import PlantParams
from ehb.plant import kernel as K
from ehb.plant.layout import GRID, N_S, Output, Param, State
from ehb.plant.trace import PlantChunk, PlantTrace

__all__ = ["Plant", "PlantChunk", "PlantTrace", "pack_params"]

#: the state slot read once per controller step, as a plain int (numpy indexes
#: with an IntEnum member about 150 ns slower)
_Y = int(State.Y)


def _check_pwm(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:  # also false for NaN
        raise ValueError(f"{name} must be a duty in [0, 1], got {value!r}")
    return value


def pack_params(params: PlantParams) -> np.ndarray:
    """The parameter set as the kernel's flat array, one slot per ``layout.Param``."""
    return np.array([slot.of(params) for slot in Param], dtype=float)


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
        self.X = np.zeros(N_S)
        self._bufq = np.zeros(max(1, int(self._P[Param.NDQ])))
        self._bufx = np.zeros(max(1, int(self._P[Param.NDX])))
        self.reset()

    def reset(self, pressure_mpa: float = 0.0) -> None:
        """Motor at rest, valve closed, both pressures at ``pressure_mpa``."""
        if not 0.0 <= pressure_mpa <= 50.0:
            raise ValueError(f"initial pressure must lie in [0, 50] MPa, got {pressure_mpa!r}")
        self.X[:] = 0.0
        self.X[State.PH] = self.X[State.Y] = pressure_mpa * 1e6
        self.X[State.STUCK] = 1.0
        self._bufq[:] = 0.0
        self._bufx[:] = 0.0

    def retune(self, params: PlantParams) -> None:
        """Swap in new parameter values mid-run, keeping the state (drift studies).

        The time grid, the delays and the PWM carrier must stay as they are.
        """
        new = pack_params(params)
        if any(new[i] != self._P[i] for i in GRID):
            raise ValueError("retune cannot change the time step, substeps, delays or the "
                             "valve PWM frequency; build a new Plant for that")
        self.params = params
        self._P = new

    # -- stepping -------------------------------------------------------------
    def advance_into(self, motor_pwm: float, valve_pwm: float, n_ticks: int,
                     trace: PlantTrace, row0: int) -> None:
        """Advance ``n_ticks`` ticks at constant duties, filling rows
        ``row0 .. row0 + n_ticks - 1`` of ``trace`` (row ``row0 + k`` is tick ``k``).

        The fast path for loops that keep one trace for a whole run.
        """
        um = _check_pwm("motor_pwm", motor_pwm)
        uv = _check_pwm("valve_pwm", valve_pwm)
        out = trace._raw
        if n_ticks < 0 or row0 < 0 or row0 + n_ticks > out.shape[0]:
            raise ValueError(f"rows {row0}..{row0 + n_ticks} do not fit the trace "
                             f"of {out.shape[0]} ticks")
        self._kernel(self._P, self.X, self._bufq, self._bufx, um, uv, n_ticks, out, row0)

    def write_state(self, trace: PlantTrace, row: int) -> None:
        """Write the present state into ``trace`` row ``row``, as a tick would end
        here: pressures, speed and valve position; current, power and flow zero
        (no tick ran). The start row of a run, right after ``reset``."""
        r = trace._raw[row]
        r[:] = 0.0
        r[Output.Y] = self.X[State.Y]
        r[Output.PH] = self.X[State.PH]
        r[Output.W] = self.X[State.W]
        r[Output.X] = self.X[State.X]

    def advance(self, motor_pwm: float, valve_pwm: float, n_ticks: int = 1) -> PlantChunk:
        """Advance ``n_ticks`` plant ticks at constant commands."""
        trace = PlantTrace(n_ticks)
        self.advance_into(motor_pwm, valve_pwm, n_ticks, trace, 0)
        return trace.chunk()

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantChunk:
        """Advance one plant tick; all its outputs. (Behind the plug-in contract,
        with a sensor and a :class:`~ehb.plant.PlantReading`, it is
        :class:`~ehb.plant.SensedPlant`.)"""
        return self.advance(motor_pwm, valve_pwm, 1)

    # -- read-outs ------------------------------------------------------------
    @property
    def pressure_mpa(self) -> float:
        """True wheel-cylinder pressure (MPa)."""
        return float(self.X[_Y] * 1e-6)

    @property
    def motor_energy_j(self) -> float:
        """Electrical energy drawn by the motor since reset (J)."""
        return float(self.X[State.EMOT])

    @property
    def valve_energy_j(self) -> float:
        """Electrical energy drawn by the valve coil since reset (J)."""
        return float(self.X[State.EVAL])

    @property
    def hydraulic_work_j(self) -> float:
        """Hydraulic work delivered by the pump since reset, integral of pTi*q (J)."""
        return float(self.X[State.WHYD])

    def stored_energy_j(self) -> float:
        """Energy stored in the compliances now (J), for the linear P-V law."""
        Ch = self.params.line.hose_compliance_m3_per_pa
        Cw = self._P[Param.CW]
        return float(0.5 * Ch * self.X[State.PH] ** 2 + 0.5 * Cw * self.X[State.Y] ** 2)
