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
  cannot follow a falling motor input, so steps from rest are its experiment;
* coast runs (not in the paper; off unless asked for, ``COAST_RUNS`` is the
  plan the family benchmark and ``ehb identify --coast-runs`` use): from rest,
  the motor at full PWM for each of ``coast_pulses_s``, or until the pressure
  reaches each of ``coast_to_mpa``, then ``coast_rest_s`` with the motor off
  and valve 6 closed (the coast), then a full release; ``coast_repeats``
  times over. Their stops, from short pulses to a few MPa, are what the coast
  gain's schedule (``ehb.ident.coast``, docs/model.md §28) is measured on.

The plan is a list of steps (``_plan``: "run these duties for so long", "run
the motor until the pressure reaches X"), drawn before anything runs (the
PRBS does not depend on the plant). A rig carries them out: on the library
plant one compiled call runs the whole plan (``_run_plan``, numba, calling the
plant kernel as ``Plant.advance_into`` does, once per step); ``compiled=False``
runs the same steps from Python one ``advance_into`` at a time, the readable
twin, and gives the same record to the bit (``tests/test_ident_speed.py``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from ehb.ident.data import Dataset
from ehb.params import PlantParams
from ehb.plant import Plant, PlantLike, PlantTrace, as_reading
from ehb.plant.embed import HAVE_NUMBA, OUTPUT_Y, STATE_Y, kernel, kernel_arrays, runs_kernel
from ehb.plant.sensors import PressureSensor

MOTOR_LEVELS = (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8,
                0.85, 0.9, 0.95, 1.0)
#: the coast runs of the design workflow's bench plan (``BenchSettings(**COAST_RUNS)``)
COAST_RUNS: Mapping[str, Any] = MappingProxyType({"coast_pulses_s": (0.03, 0.06),
                                                  "coast_to_mpa": (0.25, 0.5, 1.0, 2.0, 4.0)})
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
    coast_pulses_s: tuple[float, ...] = ()
    coast_to_mpa: tuple[float, ...] = ()
    coast_rest_s: float = 0.4
    coast_repeats: int = 2

    def __post_init__(self) -> None:
        for name in ("motor_levels", "valve_levels"):
            lv = getattr(self, name)
            if not lv or any(not 0.0 < x <= 1.0 for x in lv):
                raise ValueError(f"bench {name} must be PWM levels in (0, 1]")
        for name in ("coast_pulses_s", "coast_to_mpa"):
            if not isinstance(getattr(self, name), tuple):
                raise ValueError(f"bench {name} must be a tuple of numbers (empty: none), got "
                                 f"{getattr(self, name)!r}")
        if any(not (math.isfinite(x) and 0.0 < x <= 1.0) for x in self.coast_pulses_s):
            raise ValueError(f"bench coast_pulses_s must be times in (0, 1] s, got "
                             f"{self.coast_pulses_s!r}")
        if any(not (math.isfinite(x) and 0.0 < x < self.max_pressure_mpa)
               for x in self.coast_to_mpa):
            raise ValueError(f"bench coast_to_mpa must be pressures in (0, max_pressure_mpa = "
                             f"{self.max_pressure_mpa:g}) MPa, got {self.coast_to_mpa!r}")
        if not (math.isfinite(self.coast_rest_s) and 0.3 <= self.coast_rest_s <= 5.0):
            raise ValueError(f"bench coast_rest_s must lie in [0.3, 5] s (the coast is measured "
                             f"over 0.3 s), got {self.coast_rest_s!r}")
        if (isinstance(self.coast_repeats, bool) or not isinstance(self.coast_repeats, int)
                or not 1 <= self.coast_repeats <= 10):
            raise ValueError(f"bench coast_repeats must lie in 1..10, got {self.coast_repeats!r}")


class _Step(NamedTuple):
    """One step of the plan: ``run`` holds ``um``/``uv`` for ``seconds``; ``until``
    runs the motor at ``um`` in blocks of ``every_s`` until the pressure reaches
    ``pressure_mpa``, for at most ``limit_s``."""

    kind: str
    um: float
    uv: float
    seconds: float = 0.0
    pressure_mpa: float = 0.0
    limit_s: float = 0.0
    every_s: float = 0.0


def _plan(s: BenchSettings) -> list[_Step]:
    """The experiment plan as steps, in order (the PRBS drawn here: it does not
    depend on the plant)."""
    steps: list[_Step] = []
    for level in s.motor_levels:
        steps.append(_Step("run", 0.0, 0.0, s.rest_s))
        steps.append(_Step("until", level, 0.0, pressure_mpa=s.max_pressure_mpa,
                           limit_s=s.step_s, every_s=0.02))
        steps.append(_Step("run", 0.0, 1.0, s.release_s))
    for level in s.valve_levels:
        steps.append(_Step("until", 1.0, 0.0, pressure_mpa=s.release_from_mpa, limit_s=3.0,
                           every_s=0.02))
        steps.append(_Step("run", 0.0, 0.0, s.rest_s))
        steps.append(_Step("run", 0.0, level, s.step_s))
        steps.append(_Step("run", 0.0, 1.0, s.release_s))
    rng = np.random.default_rng(s.seed + 500)
    for _ in range(s.prbs_runs if s.prbs_s > 0 else 0):
        steps.append(_Step("until", 1.0, 0.0, pressure_mpa=s.release_from_mpa, limit_s=3.0,
                           every_s=0.02))
        steps.append(_Step("run", 0.0, 0.0, s.rest_s))
        elapsed = 0.0
        level = s.prbs_level
        while elapsed < s.prbs_s - 1e-9:
            hold = 0.02 * int(rng.integers(1, 6))       # 20-100 ms
            steps.append(_Step("run", 0.0, level, hold))
            level = 0.0 if level > 0 else s.prbs_level
            elapsed += hold
        steps.append(_Step("run", 0.0, 1.0, s.release_s))
    for _ in range(s.coast_repeats if s.coast_pulses_s or s.coast_to_mpa else 0):
        # from rest: full PWM, a stop, the coast with valve 6 closed, a release
        rise = ([_Step("run", 1.0, 0.0, pulse) for pulse in s.coast_pulses_s]
                + [_Step("until", 1.0, 0.0, pressure_mpa=p, limit_s=3.0, every_s=0.01)
                   for p in s.coast_to_mpa])
        for r in rise:
            steps += [_Step("run", 0.0, 0.0, s.rest_s), r,
                      _Step("run", 0.0, 0.0, s.coast_rest_s), _Step("run", 0.0, 1.0, s.release_s)]
    return steps


def _blocks(limit_s: float, every_s: float) -> int:
    """How many blocks ``_Rig.until``'s clock allows (the same float sums)."""
    n, t = 0, 0.0
    while t < limit_s - 1e-9:
        n += 1
        t += every_s
    return n


_advance = kernel()
_EMPTY_PLAN = ("the bench plan runs no tick: give its rest, step or release times at "
               "least one plant tick")


def _run_plan(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, until: Any, um: Any, uv: Any,
              n_ticks: Any, pressure_mpa: Any, blocks: Any, y: Any, um_rec: Any,
              uv_rec: Any) -> int:  # pragma: no cover - jit
    """The whole plan on the library plant, as ``_LibraryRig`` runs it step by step.

    ``y[0]`` gets the start pressure and ``y[1 + k]``, ``um_rec[k]``, ``uv_rec[k]``
    tick ``k``'s true pressure (MPa) and duties; returns the number of ticks.
    """
    level = X[STATE_Y] * 1e-6              # Plant.pressure_mpa
    y[0] = level
    row = 0
    for i in range(until.shape[0]):
        reps = blocks[i] if until[i] else 1
        n = n_ticks[i]
        for _ in range(reps):
            if until[i] and not level < pressure_mpa[i]:
                break
            if n <= 0:
                break
            # one Plant.advance_into(um, uv, n, trace, 0) on a trace of n ticks
            _advance(P, X, bufq, bufx, um[i], uv[i], n, out, 0)
            for k in range(n):
                y[1 + row + k] = out[k, OUTPUT_Y] * 1e-6    # PlantTrace.pressure_mpa
                um_rec[row + k] = um[i]
                uv_rec[row + k] = uv[i]
            row += n
            level = X[STATE_Y] * 1e-6
    return row


def _measure(y: Any, w: Any, every: int, noise: float, resolution: float, offset: float,
             lo: float, hi: float, out: Any) -> None:  # pragma: no cover - jit
    """``PressureSensor.measure`` on a whole record: the same sums, half-to-even
    rounding and clipping, held between sample ticks."""
    held = 0.0
    for j in range(out.shape[0]):
        if j % every == 0:
            v = y[j] + offset + noise * w[j]
            if resolution > 0.0:
                # np.round: half to even, and the sign of a value rounded to zero
                q = v / resolution
                v = math.copysign(round(q), q) * resolution
            # np.clip keeps v where it equals a bound (a rounded -0.0 stays -0.0)
            if v < lo:
                v = lo
            if v > hi:
                v = hi
            held = v
        out[j] = held


def _compile(fn: Any) -> Any:
    if not HAVE_NUMBA or os.environ.get("EHB_NO_NUMBA", "") not in ("", "0"):
        return None
    from ehb.jit import njit_cached

    # the plant kernel is compiled in: its cache goes when the kernel changes
    return njit_cached(fn, depends=("ehb.plant.kernel", "ehb.plant.embed"), nogil=True)


_run_plan_jit = _compile(_run_plan)
_measure_jit = _compile(_measure)


def run_steps(plant: Plant, um: np.ndarray, uv: np.ndarray, n_ticks: np.ndarray) -> np.ndarray:
    """The true pressure (MPa) of ``plant`` run ``n_ticks[i]`` ticks at duties
    ``(um[i], uv[i])``, step after step, in one call of the plan's runner
    (compiled where numba is): row 0 the start, row ``1 + k`` the end of tick ``k``.
    """
    n_ticks = np.maximum(np.asarray(n_ticks, dtype=np.int64), 0)
    um, uv = np.asarray(um, dtype=float), np.asarray(uv, dtype=float)
    steps, total = n_ticks.size, int(np.sum(n_ticks))
    if _run_plan_jit is None or not runs_kernel(plant):
        # the readable twin: one Plant.advance_into a step
        trace = PlantTrace(total)
        start, row = plant.pressure_mpa, 0
        for i in range(steps):
            plant.advance_into(float(um[i]), float(uv[i]), int(n_ticks[i]), trace, row)
            row += int(n_ticks[i])
        return np.concatenate([[start], trace.pressure_mpa])
    ka = kernel_arrays(plant, PlantTrace(max(1, int(n_ticks.max(initial=1)))))
    y = np.empty(total + 1)
    _run_plan_jit(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, np.zeros(steps, dtype=np.bool_), um,
                  uv, n_ticks, np.zeros(steps), np.ones(steps, dtype=np.int64), y,
                  np.empty(total), np.empty(total))
    return y


def _record_compiled(plant: Plant, sensor: PressureSensor, rng: np.random.Generator,
                     steps: list[_Step]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measured pressure and both duties of ``steps`` on the library plant, in
    one compiled call (the record ``_LibraryRig`` makes; ``sensor`` for its
    constants, ``rng`` its generator, not drawn from before)."""
    dt = plant.dt_s
    for st in steps:        # what Plant.advance_into checks on each call
        for name, duty in (("motor_pwm", st.um), ("valve_pwm", st.uv)):
            if not 0.0 <= duty <= 1.0:
                raise ValueError(f"{name} must be a duty in [0, 1], got {duty!r}")
    until = np.array([st.kind == "until" for st in steps], dtype=np.bool_)
    n_ticks = np.array([round((st.every_s if st.kind == "until" else st.seconds) / dt)
                        for st in steps], dtype=np.int64)
    blocks = np.array([_blocks(st.limit_s, st.every_s) if st.kind == "until" else 1
                       for st in steps], dtype=np.int64)
    um = np.array([st.um for st in steps], dtype=float)
    uv = np.array([st.uv for st in steps], dtype=float)
    p_stop = np.array([st.pressure_mpa for st in steps], dtype=float)
    most = int(np.sum(np.maximum(n_ticks, 0) * blocks))
    trace = PlantTrace(max(1, int(n_ticks.max(initial=1))))
    ka = kernel_arrays(plant, trace)
    y = np.empty(most + 1)
    um_rec = np.empty(most)
    uv_rec = np.empty(most)
    n = _run_plan_jit(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, until, um, uv, n_ticks, p_stop,
                      blocks, y, um_rec, uv_rec)
    if n == 0:
        raise ValueError(_EMPTY_PLAN)
    # the sensor's draws for ticks 0..n in one call: a Generator's stream does not
    # depend on how it is drawn in chunks, so they are those of sensor.measure
    w = rng.standard_normal(n + 1)
    measured = np.empty(n + 1)
    _measure_jit(y[:n + 1], w, sensor.every, sensor.noise, sensor.resolution, sensor.offset,
                 sensor.lo, sensor.hi, measured)
    return measured, um_rec[:n], uv_rec[:n]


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
              *, plant: Plant | PlantLike | None = None, compiled: bool = True) -> Dataset:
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
    compiled : bool
        On the library plant, run the whole plan in one compiled call (default,
        when numba is there); ``False`` steps it from Python. The record is the
        same to the bit.

    Decisions of the plan ("run the motor until the pressure reaches X", the
    safety limit) use what the bench reads: a plug-in plant's reading, as on a
    real bench. The library plant's bench decides on its true pressure, as it
    always has: on the noisy reading, the default plan with seeds 0 and 1
    would stop one 20 ms block earlier, and the record and the models
    identified from it would change.
    """
    s = settings if settings is not None else BenchSettings()
    steps = _plan(s)
    rig: _Rig
    if plant is None or isinstance(plant, Plant):
        lib = plant if plant is not None else Plant(params)
        lib.reset(0.0)
        rng = np.random.default_rng(s.seed)
        sensor = PressureSensor(lib.params.sensor, lib.dt_s, rng)
        if compiled and _run_plan_jit is not None and runs_kernel(lib):
            pressure, um, uv = _record_compiled(lib, sensor, rng, steps)
            um = np.concatenate([um, um[-1:]])
            uv = np.concatenate([uv, uv[-1:]])
            return Dataset(np.arange(pressure.size) * lib.dt_s, um, uv, pressure,
                           source="virtual bench")
        rig = _LibraryRig(lib, sensor)
    else:
        plant.reset(0.0)
        rig = _PlantLikeRig(plant, 0.0)
    for st in steps:
        if st.kind == "until":
            rig.until(st.um, st.pressure_mpa, limit_s=st.limit_s, every_s=st.every_s)
        else:
            rig.run(st.um, st.uv, st.seconds)
    if not rig.um:
        raise ValueError(_EMPTY_PLAN)
    pressure = rig.measured()
    um = np.concatenate([*rig.um, rig.um[-1][-1:]])
    uv = np.concatenate([*rig.uv, rig.uv[-1][-1:]])
    t = np.arange(pressure.size) * rig.dt_s
    return Dataset(t, um, uv, pressure, source="virtual bench")
