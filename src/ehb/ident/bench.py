"""The virtual test bench: the paper's identification experiments on the plant.

A bench script drives the simulated plant open loop, with PWM commands changed
on the 10 ms (motor) and 20 ms (valve) grids, and records what a bench records:
time, both PWM commands and the wheel-pressure *sensor* at 1 kHz, with its noise
and quantisation. Two experiments, run back to back in one recording:

* motor steps: from rest, PWM steps to each level in ``MOTOR_LEVELS`` for
  ``step_s`` (cut short at the bench's safety limit ``max_pressure_mpa``), then
  a full valve release back to zero (Figures 5a, 6a, 7, 8);
* valve steps: the motor raises the pressure to ``release_from_mpa`` and stops,
  a short hold, then valve PWM steps to each level in ``VALVE_LEVELS`` for
  ``step_s``, then a full release (Figures 5b, 6b);
* valve PRBS: from the same start, the valve PWM switches between 0 and
  ``prbs_level`` at random multiples of the 20 ms carrier period for
  ``prbs_s`` (a two-level PRBS in PWM is one in the linearised input too).
  The motor stage gets no PRBS: with the pump's check valves the pressure
  cannot follow a falling motor input, so steps from rest are its experiment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.ident.data import Dataset
from ehb.params import PlantParams
from ehb.plant import kernel as K
from ehb.plant.model import Plant
from ehb.plant.sensors import PressureSensor

MOTOR_LEVELS = (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8,
                0.85, 0.9, 0.95, 1.0)
VALVE_LEVELS = (0.03, 0.06, 0.09, 0.12, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8,
                0.9, 1.0)


@dataclass(frozen=True)
class BenchSettings:
    """The experiment plan; times in s, pressures in MPa."""

    motor_levels: tuple[float, ...] = MOTOR_LEVELS
    valve_levels: tuple[float, ...] = VALVE_LEVELS
    rest_s: float = 0.3
    step_s: float = 1.0
    release_s: float = 1.5
    release_from_mpa: float = 8.0
    max_pressure_mpa: float = 16.0
    prbs_s: float = 1.5
    prbs_level: float = 0.5
    prbs_runs: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("motor_levels", "valve_levels"):
            lv = getattr(self, name)
            if not lv or any(not 0.0 < x <= 1.0 for x in lv):
                raise ValueError(f"bench {name} must be PWM levels in (0, 1]")


class _Recorder:
    """Steps the plant in whole ticks and keeps the commands and true pressure."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.um: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.y: list[np.ndarray] = []
        self._out = K.empty_outputs(20000)

    def run(self, um: float, uv: float, seconds: float) -> float:
        n = round(seconds / self.plant.dt_s)
        while n > 0:
            m = min(n, self._out.shape[0])
            self.plant.advance_into(um, uv, m, self._out, 0)
            self.um.append(np.full(m, um))
            self.uv.append(np.full(m, uv))
            self.y.append(self._out[:m, K.O_Y] * 1e-6)
            n -= m
        return self.plant.pressure_mpa

    def until(self, um: float, pressure_mpa: float, limit_s: float, every_s: float) -> None:
        """Run the motor at ``um`` until the pressure reaches ``pressure_mpa``."""
        t = 0.0
        while self.plant.pressure_mpa < pressure_mpa and t < limit_s - 1e-9:
            self.run(um, 0.0, every_s)
            t += every_s


def run_bench(params: PlantParams | None = None,
              settings: BenchSettings | None = None) -> Dataset:
    """Run both experiments; the 1 kHz record as the bench's sensor saw it."""
    params = params if params is not None else PlantParams()
    s = settings if settings is not None else BenchSettings()
    plant = Plant(params)
    rec = _Recorder(plant)
    y0 = plant.pressure_mpa
    for level in s.motor_levels:
        rec.run(0.0, 0.0, s.rest_s)
        rec.until(level, s.max_pressure_mpa, limit_s=s.step_s, every_s=0.02)
        rec.run(0.0, 1.0, s.release_s)
    for level in s.valve_levels:
        rec.until(1.0, s.release_from_mpa, limit_s=3.0, every_s=0.02)
        rec.run(0.0, 0.0, s.rest_s)
        rec.run(0.0, level, s.step_s)
        rec.run(0.0, 1.0, s.release_s)
    rng = np.random.default_rng(s.seed + 500)
    for _ in range(s.prbs_runs if s.prbs_s > 0 else 0):
        rec.until(1.0, s.release_from_mpa, limit_s=3.0, every_s=0.02)
        rec.run(0.0, 0.0, s.rest_s)
        elapsed = 0.0
        level = s.prbs_level
        while elapsed < s.prbs_s - 1e-9:
            hold = 0.02 * int(rng.integers(1, 6))       # 20-100 ms
            rec.run(0.0, level, hold)
            level = 0.0 if level > 0 else s.prbs_level
            elapsed += hold
        rec.run(0.0, 1.0, s.release_s)
    y_true = np.concatenate([[y0], *rec.y])
    um = np.concatenate([*rec.um, rec.um[-1][-1:]])
    uv = np.concatenate([*rec.uv, rec.uv[-1][-1:]])
    sensor = PressureSensor(params.sensor, plant.dt_s, np.random.default_rng(s.seed))
    t = np.arange(y_true.size) * plant.dt_s
    return Dataset(t, um, uv, sensor.measure(y_true), source="virtual bench")
