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
from ehb.plant import Plant, PlantLike, PlantTrace, as_reading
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


class _Rig:
    """The bench's recorder: applies PWM commands for whole ticks, keeps the
    commands and the record, and says what pressure the plan's decisions see
    (``level``, MPa)."""

    def __init__(self, dt_s: float, level: float) -> None:
        self.dt_s = dt_s
        self.level = level
        self.um: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []

    def _ticks(self, um: float, uv: float, n: int) -> float:
        """Run ``n`` ticks at these duties; the decision pressure after the last."""
        raise NotImplementedError

    def measured(self) -> np.ndarray:
        """The recorded pressure of ticks 0 .. n (tick 0: before the first command)."""
        raise NotImplementedError

    def run(self, um: float, uv: float, seconds: float) -> None:
        n = round(seconds / self.dt_s)
        if n > 0:
            self.um.append(np.full(n, um))
            self.uv.append(np.full(n, uv))
            self.level = self._ticks(um, uv, n)

    def until(self, um: float, pressure_mpa: float, limit_s: float, every_s: float) -> None:
        """Run the motor at ``um`` until the pressure reaches ``pressure_mpa``."""
        t = 0.0
        while self.level < pressure_mpa and t < limit_s - 1e-9:
            self.run(um, 0.0, every_s)
            t += every_s


class _LibraryRig(_Rig):
    """The library plant, advanced a whole command at a time; its seeded sensor
    converts the true pressure afterwards. Decisions see the true pressure."""

    def __init__(self, plant: Plant, sensor: PressureSensor) -> None:
        self.plant = plant
        self.sensor = sensor
        self._y = [np.array([plant.pressure_mpa])]      # true pressure of ticks 0 .. k
        super().__init__(plant.dt_s, plant.pressure_mpa)

    def _ticks(self, um: float, uv: float, n: int) -> float:
        trace = PlantTrace(n)
        self.plant.advance_into(um, uv, n, trace, 0)
        self._y.append(trace.pressure_mpa)
        return self.plant.pressure_mpa

    def measured(self) -> np.ndarray:
        return self.sensor.measure(np.concatenate(self._y))


class _PlantLikeRig(_Rig):
    """Any plant meeting the contract, stepped tick by tick; its readings are the
    record, and what decisions see."""

    def __init__(self, plant: PlantLike, pressure_mpa: float) -> None:
        self.plant = plant
        self._readings = [pressure_mpa]
        super().__init__(plant.dt_s, pressure_mpa)

    def _ticks(self, um: float, uv: float, n: int) -> float:
        for _ in range(n):
            self._readings.append(as_reading(self.plant.step(um, uv)).pressure_mpa)
        return self._readings[-1]

    def measured(self) -> np.ndarray:
        return np.array(self._readings, dtype=float)


def run_bench(params: PlantParams | None = None, settings: BenchSettings | None = None,
              *, plant: Plant | PlantLike | None = None) -> Dataset:
    """Run the experiment plan; the 1 kHz record as the bench's sensor saw it.

    Parameters
    ----------
    params : PlantParams, optional
        The library plant and its pressure sensor (ignored when ``plant`` is given).
    settings : BenchSettings, optional
        The experiment plan (default: the paper's).
    plant : Plant or PlantLike, optional
        ``None``: a library :class:`~ehb.plant.Plant` on ``params``; a library
        ``Plant`` runs with the library's pressure sensor seeded with
        ``settings.seed``. Any other object meeting :class:`~ehb.plant.PlantLike`
        is reset to 0 MPa and stepped tick by tick; its readings are the record
        (ehb adds no sensor), the first row is the 0 MPa it was reset to.

    Decisions of the plan ("run the motor until the pressure reaches X", the
    safety limit) use what the bench reads: a plug-in plant's reading, as on a
    real bench. The library plant's bench decides on its true pressure, as it
    always has: on the noisy reading, the default plan with seeds 0 and 1
    would stop one 20 ms block earlier, and the record and the models
    identified from it would change.
    """
    s = settings if settings is not None else BenchSettings()
    rig: _Rig
    if plant is None or isinstance(plant, Plant):
        lib = plant if plant is not None else Plant(params)
        lib.reset(0.0)
        sensor = PressureSensor(lib.params.sensor, lib.dt_s, np.random.default_rng(s.seed))
        rig = _LibraryRig(lib, sensor)
    else:
        plant.reset(0.0)
        rig = _PlantLikeRig(plant, 0.0)
    for level in s.motor_levels:
        rig.run(0.0, 0.0, s.rest_s)
        rig.until(level, s.max_pressure_mpa, limit_s=s.step_s, every_s=0.02)
        rig.run(0.0, 1.0, s.release_s)
    for level in s.valve_levels:
        rig.until(1.0, s.release_from_mpa, limit_s=3.0, every_s=0.02)
        rig.run(0.0, 0.0, s.rest_s)
        rig.run(0.0, level, s.step_s)
        rig.run(0.0, 1.0, s.release_s)
    rng = np.random.default_rng(s.seed + 500)
    for _ in range(s.prbs_runs if s.prbs_s > 0 else 0):
        rig.until(1.0, s.release_from_mpa, limit_s=3.0, every_s=0.02)
        rig.run(0.0, 0.0, s.rest_s)
        elapsed = 0.0
        level = s.prbs_level
        while elapsed < s.prbs_s - 1e-9:
            hold = 0.02 * int(rng.integers(1, 6))       # 20-100 ms
            rig.run(0.0, level, hold)
            level = 0.0 if level > 0 else s.prbs_level
            elapsed += hold
        rig.run(0.0, 1.0, s.release_s)
    pressure = rig.measured()
    um = np.concatenate([*rig.um, rig.um[-1][-1:]])
    uv = np.concatenate([*rig.uv, rig.uv[-1][-1:]])
    t = np.arange(pressure.size) * rig.dt_s
    return Dataset(t, um, uv, pressure, source="virtual bench")
