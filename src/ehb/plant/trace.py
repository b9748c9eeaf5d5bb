"""What the plant gives out: a preallocated trace of ticks, and frozen chunks.

``PlantTrace`` is the buffer a loop keeps for a whole run: ``Plant.advance_into``
fills rows of it in place (the kernel writes SI into its raw rows), and its
read-outs give the signals in the library's units. ``PlantChunk`` is a frozen
copy of some ticks, what ``Plant.advance`` returns.

Units: pressures MPa, motor speed rad/s, current A, power W, valve position
(armature lift) in [0, 1], pump flow cm^3/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.plant.layout import N_O, Output

_MPA_PER_PA = 1e-6
_CM3_PER_M3 = 1e6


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


class PlantTrace:
    """The plant's outputs for ``n_ticks`` ticks, filled in place row by row.

    Row ``k`` holds tick ``k``'s end-of-tick pressures, speed and valve position
    and its tick means of current, power and flow. Each read-out returns a new
    1-D array of all rows in the library's units (read them once the rows are
    filled; reading converts the whole column).

    Examples
    --------
    >>> from ehb.plant import Plant
    >>> plant, trace = Plant(), PlantTrace(300)
    >>> plant.advance_into(1.0, 0.0, 300, trace, 0)
    >>> bool(trace.pressure_mpa[-1] > 5.0)
    True
    """

    def __init__(self, n_ticks: int) -> None:
        if n_ticks < 0:
            raise ValueError(f"a trace holds n_ticks >= 0 ticks, got {n_ticks}")
        # SI, one column per ``layout.Output``; only the plant package writes it
        self._raw = np.zeros((n_ticks, N_O))

    def __len__(self) -> int:
        return int(self._raw.shape[0])

    @property
    def pressure_mpa(self) -> np.ndarray:
        """Wheel-cylinder pressure, end of tick (MPa)."""
        return self._raw[:, Output.Y] * _MPA_PER_PA

    @property
    def hose_pressure_mpa(self) -> np.ndarray:
        """Hose-node pressure, end of tick (MPa)."""
        return self._raw[:, Output.PH] * _MPA_PER_PA

    @property
    def motor_speed_rad_s(self) -> np.ndarray:
        """Motor speed, end of tick (rad/s)."""
        return self._raw[:, Output.W].copy()

    @property
    def motor_current_a(self) -> np.ndarray:
        """Motor current, tick mean (A)."""
        return self._raw[:, Output.IM].copy()

    @property
    def motor_power_w(self) -> np.ndarray:
        """Motor electrical power, tick mean (W)."""
        return self._raw[:, Output.PMOT].copy()

    @property
    def valve_power_w(self) -> np.ndarray:
        """Valve coil electrical power, tick mean (W)."""
        return self._raw[:, Output.PVAL].copy()

    @property
    def valve_position(self) -> np.ndarray:
        """Armature lift of valve 6 in [0, 1], end of tick."""
        return self._raw[:, Output.X].copy()

    @property
    def pump_flow_cm3_s(self) -> np.ndarray:
        """Pump delivery, tick mean (cm^3/s)."""
        return self._raw[:, Output.QP] * _CM3_PER_M3

    def chunk(self) -> PlantChunk:
        """All rows as a frozen :class:`PlantChunk`."""
        return PlantChunk(
            pressure_mpa=self.pressure_mpa,
            hose_pressure_mpa=self.hose_pressure_mpa,
            motor_speed_rad_s=self.motor_speed_rad_s,
            motor_current_a=self.motor_current_a,
            motor_power_w=self.motor_power_w,
            valve_power_w=self.valve_power_w,
            valve_position=self.valve_position,
            pump_flow_cm3_s=self.pump_flow_cm3_s,
        )
