"""Many closed-loop runs in one call: the engine under ``ehb sweep``.

A run is a :class:`RunSpec` (parameter set, maneuver, controller, motor-GPC
settings, seed, duration); :func:`run_batch` runs a list of them and returns
one :class:`RunResult` per run, in the order given, each with the metrics of
``ehb simulate --json`` (the same keys and values), a status and, for a run
that failed, its error. A failing run never stops the batch.

Controllers the compiled loop supports (``ehb.sim.compiled.COMPILED``) run
through it; the others (``stgpc-dz``) through the Python loop
``ehb.sim.simulate``. Both give the same numbers (``tests/test_compiled_loop.py``).
Identifying the GPC's models is the expensive part of a GPC run (the virtual
bench, cached per parameter set by ``identified_models``), so runs are grouped
by parameter set and each set is identified once. A run with a
:class:`Calibration` skips that: its GPC runs on the calibration's models and
settings (one model file, and controller file, judged on every parameter set).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ehb.control.base import Controller
from ehb.control.compiled import CompiledController, pack_controller
from ehb.control.gpc import GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.params import PlantParams
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.plant import Plant
from ehb.results import SimResult
from ehb.sim.controllers import CONTROLLERS, PlantModels, is_gpc, make_controller
from ehb.sim.limits import time_optimal_t90
from ehb.sim.loop import _Schedule
from ehb.sim.maneuvers import MANEUVERS, Maneuver, make_maneuver
from ehb.sim.metrics import Metrics, compute_metrics

#: every key a run's metrics may hold, in the order of ``ehb simulate --json``:
#: the ``Metrics`` fields, then the pedal maneuvers' and the step's extras
METRIC_KEYS: tuple[str, ...] = (*Metrics.__dataclass_fields__, "pedal_start_s",
                                "ba_trigger_s", "t90_optimal_s")

_METRICS_FIELDS = tuple(Metrics.__dataclass_fields__)

OK = "ok"
FAILED = "failed"


@dataclass(frozen=True, eq=False)
class Calibration:
    """The GPC's models and settings for every run that carries it, instead of each
    parameter set's own identification: one unit's calibration judged on many units.

    Parameters
    ----------
    models : PlantModels
        Both stages of a model file (``ehb.sim.model_file.load_plant_models``).
    motor, valve : GPCSettings, optional
        The GPC channels' settings (a controller file's, ``ehb design``);
        ``None``: the defaults of ``ehb.sim.controllers``. A run's own
        ``settings`` replace ``motor``.
    prediction : PredictionSettings, optional
        The reference prediction of a controller file (``ehb design --predict``).

    Compared by identity (``eq=False``): the models hold arrays.
    """

    models: PlantModels
    motor: GPCSettings | None = None
    valve: GPCSettings | None = None
    prediction: PredictionSettings | None = None

    def controller(self, name: str, motor: GPCSettings | None = None) -> Controller:
        """The GPC controller ``name`` on these models (``motor`` over :attr:`motor`)."""
        from ehb.sim.model_file import controller_from_models

        return controller_from_models(name, self.models, motor_gpc=motor or self.motor,
                                      valve_gpc=self.valve, prediction=self.prediction)


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of a batch.

    Parameters
    ----------
    params : PlantParams
        The plant (and sensor) parameter set.
    maneuver : str
        A maneuver name of ``ehb simulate --list``.
    controller : str
        A controller name of ``ehb simulate --list``.
    settings : GPCSettings, optional
        The motor GPC's settings (``--np``, ``--nu``, ``--gamma``; build them
        with ``dataclasses.replace(MOTOR_GPC, Np=..)``); GPC controllers only.
        ``None``: ``ehb.sim.controllers.MOTOR_GPC``.
    seed : int
        Sensor-noise seed (``--seed``), >= 0.
    duration_s : float, optional
        Length of the run (``--duration``); ``None``: the maneuver's own.
    target_mpa : float, optional
        Step target (``--target``), ``step`` only; ``None``: 8 MPa.
    calibration : Calibration, optional
        The GPC's models and settings (GPC controllers only); ``None``: the
        models identified on ``params`` (``identified_models``).
    """

    params: PlantParams
    maneuver: str
    controller: str
    settings: GPCSettings | None = None
    seed: int = 0
    duration_s: float | None = None
    target_mpa: float | None = None
    calibration: Calibration | None = None

    def __post_init__(self) -> None:
        known = [*MANEUVERS, *PEDAL_MANEUVERS]
        if self.maneuver not in known:
            raise ValueError(f"unknown maneuver {self.maneuver!r}; known: {', '.join(known)}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {self.controller!r}; "
                             f"known: {', '.join(CONTROLLERS)}")
        if self.settings is not None and not is_gpc(self.controller):
            raise ValueError(f"GPC settings apply to the GPC controllers, not "
                             f"{self.controller}; pass settings=None")
        if self.calibration is not None and not is_gpc(self.controller):
            raise ValueError(f"a calibration holds the GPC's models, not {self.controller}'s; "
                             "pass calibration=None")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        # the maneuver's own checks (duration range, target only for step)
        make_maneuver(self.maneuver, self.duration_s, self.target_mpa)

    def make_maneuver(self) -> Maneuver:
        """The run's maneuver."""
        return make_maneuver(self.maneuver, self.duration_s, self.target_mpa)


@dataclass(frozen=True)
class RunResult:
    """What one run gave.

    Attributes
    ----------
    spec : RunSpec
        The run.
    status : str
        ``"ok"`` or ``"failed"``.
    metrics : dict
        For ``"ok"``: the metrics of ``ehb simulate --json`` (keys of
        ``METRIC_KEYS``; the pedal and step extras where they apply). Empty
        for a failed run.
    error : str or None
        For ``"failed"``: the error, one line (exception type and message).
    engine : str
        ``"compiled"`` or ``"python"``: which loop ran it (``""`` if it failed
        before either ran).
    plant_s : float
        Simulated plant time of the run (s); 0 for a run that failed before.
    result : SimResult or None
        The whole time series, with ``traces=True``.
    """

    spec: RunSpec
    status: str
    metrics: dict[str, object] = field(default_factory=dict)
    error: str | None = None
    engine: str = ""
    plant_s: float = 0.0
    result: SimResult | None = None

    @property
    def ok(self) -> bool:
        return self.status == OK


@lru_cache(maxsize=64)
def _maneuver(name: str, duration_s: float | None, target_mpa: float | None) -> Maneuver:
    """``RunSpec.make_maneuver``, built once per batch process (a maneuver is not
    changed by a run)."""
    return make_maneuver(name, duration_s, target_mpa)


@lru_cache(maxsize=64)
def _t90_optimal(params: PlantParams, target_mpa: float) -> float:
    return time_optimal_t90(params, target_mpa)


def run_metrics(result: SimResult, maneuver: Maneuver, params: PlantParams
                ) -> dict[str, object]:
    """The metrics ``ehb simulate --json`` prints for ``result`` (as ``cli.run_one``)."""
    m = compute_metrics(result, maneuver)
    # Metrics.to_dict()'s keys and values, without dataclasses.asdict's deep copy
    metrics: dict[str, object] = {k: getattr(m, k) for k in _METRICS_FIELDS}
    if result.pedal is not None:
        metrics["pedal_start_s"] = result.pedal.pedal_start_s
        metrics["ba_trigger_s"] = result.ba_trigger_s
    if maneuver.is_step and maneuver.step_target_mpa is not None:
        metrics["t90_optimal_s"] = _t90_optimal(params, maneuver.step_target_mpa)
    return metrics


def _error_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _check_finite(result: SimResult) -> None:
    bad = np.flatnonzero(~np.isfinite(result.pressure))
    if bad.size:
        raise FloatingPointError(f"numeric blow-up: the pressure is not finite from "
                                 f"t = {bad[0] * result.dt_s:g} s on")


class _Group:
    """What the runs on one parameter set share: the plant, the packed controllers
    (the GPC's design is the same for every run), the schedules of reference maneuvers."""

    def __init__(self, params: PlantParams,
                 shared: dict[tuple[object, ...], CompiledController | None],
                 schedules: dict[tuple[object, ...], _Schedule]) -> None:
        self.params = params
        self._plant: Plant | None = None
        self.packed: dict[tuple[object, ...], CompiledController | None] = {}
        #: the packed controllers of calibrations and the reference maneuvers'
        #: schedules, shared by every set of the batch
        self.shared = shared
        self.schedules = schedules
        self._noise: dict[int, np.ndarray] = {}

    def noise(self, seed: int, n_ticks: int) -> np.ndarray:
        """The pressure sensor's draws for ``seed``, at least ``n_ticks`` (kept per seed)."""
        from ehb.sim.compiled import noise_sequence

        w = self._noise.get(seed)
        if w is None or w.shape[0] < n_ticks:
            if len(self._noise) >= 16:      # a few seeds per parameter set: memory stays flat
                self._noise.clear()
            w = self._noise[seed] = noise_sequence(self.params, seed, n_ticks)
        return w

    @property
    def plant(self) -> Plant:
        if self._plant is None:
            self._plant = Plant(self.params)
        return self._plant


def _packed(spec: RunSpec, group: _Group) -> CompiledController | None:
    """The run's controller packed for the compiled loop, or None if it has no twin."""
    cal = spec.calibration
    packed = group.shared if cal is not None else group.packed
    key = (cal, spec.controller, spec.settings)       # a calibration by identity (eq=False)
    if key not in packed:
        try:
            packed[key] = pack_controller(_controller(spec))
        except ValueError:              # no compiled twin (Nu > 2): the Python loop
            packed[key] = None
    return packed[key]


def _controller(spec: RunSpec) -> Controller:
    if spec.calibration is not None:
        return spec.calibration.controller(spec.controller, spec.settings)
    return make_controller(spec.controller, spec.params, motor_gpc=spec.settings)


def _run_compiled(spec: RunSpec, maneuver: Maneuver, cc: CompiledController, group: _Group,
                  traces: bool) -> SimResult:
    from ehb.sim.compiled import run_compiled, schedule

    sched = None
    if maneuver.pedal is None and not traces:      # the same grid and reference every run
        # of the batch: a reference maneuver's schedule depends on the tick lengths only
        mkey = (spec.maneuver, spec.duration_s, spec.target_mpa, cc.dt_s, group.plant.dt_s)
        sched = group.schedules.get(mkey)
        if sched is None:
            sched = group.schedules[mkey] = schedule(maneuver, cc, group.plant, spec.seed)
    n_ticks = round(maneuver.duration_s / group.plant.dt_s) + 1
    return run_compiled(maneuver, cc, group.plant, spec.seed, spec.controller, sched,
                        group.noise(spec.seed, n_ticks))


def _run(spec: RunSpec, group: _Group, traces: bool, compiled: bool) -> RunResult:
    from ehb.sim.compiled import COMPILED, LOOP_COMPILED
    from ehb.sim.loop import simulate

    engine = ""
    try:
        maneuver = _maneuver(spec.maneuver, spec.duration_s, spec.target_mpa)
        cc = (_packed(spec, group) if compiled and LOOP_COMPILED and spec.controller in COMPILED
              else None)
        if cc is not None:
            engine = "compiled"
            result = _run_compiled(spec, maneuver, cc, group, traces)
        else:
            engine = "python"
            result = simulate(maneuver, _controller(spec), spec.params, seed=spec.seed)
        _check_finite(result)
        metrics = run_metrics(result, maneuver, spec.params)
    except Exception as exc:  # noqa: BLE001 - a failing run is recorded, the batch goes on
        return RunResult(spec, FAILED, error=_error_text(exc), engine=engine)
    plant_s = float(result.t[-1]) if result.t.size else 0.0
    return RunResult(spec, OK, metrics, None, engine, plant_s, result if traces else None)


def run_one(spec: RunSpec, traces: bool = False, compiled: bool = True) -> RunResult:
    """One run (as ``run_batch([spec])[0]``); a failure of the run is recorded, not raised."""
    return run_batch([spec], traces, compiled=compiled)[0]


def run_batch(runs: Sequence[RunSpec], traces: bool = False, *, compiled: bool = True,
              progress: Callable[[RunResult], None] | None = None) -> list[RunResult]:
    """Run every spec of ``runs``; one :class:`RunResult` per run, in the order given.

    Parameters
    ----------
    runs : sequence of RunSpec
        The runs.
    traces : bool
        Keep each run's :class:`~ehb.results.SimResult` in ``RunResult.result``
        (memory grows with the runs; off for sweeps).
    compiled : bool
        Use the compiled loop for the controllers it supports (default);
        ``False`` runs everything through the Python loop.
    progress : callable, optional
        Called with each result as it is done (in the order runs are done).

    Returns
    -------
    list of RunResult
        ``results[i]`` belongs to ``runs[i]``. A run that fails (bad
        parameters for the plant, a numeric blow-up, a failed
        identification) has ``status == "failed"`` and its ``error``.

    Examples
    --------
    >>> from ehb.params import PlantParams
    >>> res = run_batch([RunSpec(PlantParams(), "step", "pid", duration_s=0.5)])
    >>> res[0].status, sorted(res[0].metrics)[:2]
    ('ok', ['energy_j', 'energy_motor_j'])
    """
    for i, spec in enumerate(runs):
        if not isinstance(spec, RunSpec):
            raise TypeError(f"runs[{i}] is a {type(spec).__name__}, not a RunSpec")
    # group by parameter set, so each set's identification (cached) runs once,
    # keeping the first appearance's order
    groups: dict[PlantParams, list[int]] = {}
    for i, spec in enumerate(runs):
        groups.setdefault(spec.params, []).append(i)
    out: list[RunResult | None] = [None] * len(runs)
    shared: dict[tuple[object, ...], CompiledController | None] = {}
    schedules: dict[tuple[object, ...], _Schedule] = {}
    for params, idx in groups.items():
        ident_error = _identify(params, [runs[i] for i in idx])
        group = _Group(params, shared, schedules)
        for i in idx:
            spec = runs[i]
            if (ident_error is not None and is_gpc(spec.controller)
                    and spec.calibration is None):
                res = RunResult(spec, FAILED, error=ident_error)
            else:
                res = _run(spec, group, traces, compiled)
            out[i] = res
            if progress is not None:
                progress(res)
    return [r for r in out if r is not None]


def _identify(params: PlantParams, specs: list[RunSpec]) -> str | None:
    """Identify ``params``'s models once if a GPC run needs them; the error, if any."""
    if not any(is_gpc(s.controller) and s.calibration is None for s in specs):
        return None
    from ehb.sim.controllers import identified_models

    try:
        identified_models(params)
    except Exception as exc:  # noqa: BLE001 - recorded for each GPC run of the set
        return f"identification failed: {_error_text(exc)}"
    return None
