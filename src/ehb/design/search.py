"""``ehb design``: tune the GPC pair for a model file by closed-loop simulation.

Every candidate setting of the two GPC channels runs, with the eq-40 dead zone
of ``gpc-dz``, on the identified models as a plant (:class:`ModelPlant`, the
compiled :func:`run_surrogate`) and on each member of the uncertainty set
(:data:`UNCERTAINTY`), through the design maneuvers (:data:`DESIGN_MANEUVERS`),
and each run costs :func:`~ehb.design.cost.run_cost` (``ehb.design.cost`` states
the formula; docs/design.md its weights). A candidate's
cost is ``0.5 * mean + 0.5 * worst`` over the uncertainty set of each model's
mean over the maneuvers: it must hold on the worst member, not only on the
identified one.

The search is coordinate-wise on a stated grid (:data:`MOTOR_GRID`,
:data:`VALVE_GRID`): every motor setting with the shipped valve channel, then
every valve setting with the best motor channel. ``--np/--nu/--gamma`` fix
the motor channel's setting by hand (the grid keeps only that value).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np

from ehb.control.coast import CoastSettings
from ehb.control.compiled import pack_controller
from ehb.control.gpc import GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.control.split import MotorValveController
from ehb.design.cost import DESIGN_MANEUVERS, DesignManeuver, RunScore, run_cost
from ehb.design.surrogate import (
    NOISE_MPA,
    RESOLUTION_MPA,
    SurrogateArrays,
    full_input_t90,
    run_surrogate,
)
from ehb.design.uncertainty import UNCERTAINTY, Perturbation, perturb
from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC, PlantModels, gpc_from_models

#: share of the worst uncertainty member in a candidate's cost (the rest: the mean)
W_WORST = 0.5

#: the searched motor settings: Np, Nu, gamma, observer pole (hold start on)
MOTOR_GRID: dict[str, tuple[float, ...]] = {
    "Np": (6, 8, 10, 13, 16, 20, 25), "Nu": (1, 2), "gamma": (0.1, 1.0, 10.0),
    "observer_pole": (0.0, 0.6, 0.8)}
#: the searched valve settings: Np, gamma (Nu = 1, observer pole 0.8)
VALVE_GRID: dict[str, tuple[float, ...]] = {"Np": (1, 2, 3, 5), "gamma": (0.001, 0.01, 0.1)}
#: with ``--predict``: the searched ramp horizon and dead-zone lead (s)
PREDICTION_GRID: dict[str, tuple[float, ...]] = {"horizon_s": (0.03, 0.06, 0.1, 0.15),
                                                  "lead_s": (0.03, 0.06)}
#: with ``--predict --track``, last: the motor channel's tracking mode tried on the best
#: pair (``GPCSettings.track_ramp_steps``; 10 steps chosen on the family's ``design``
#: split, docs/model.md §25), kept where it costs less
TRACK_GRID: tuple[int, ...] = (10,)


@dataclass(frozen=True)
class Candidate:
    """One setting of the pair and what it scored.

    ``cost`` is the design cost (module notes); ``per_model`` the mean run
    cost on each uncertainty member (in :data:`UNCERTAINTY`'s order);
    ``nominal``/``worst`` the judged numbers on the identified model and the
    worst over the set (max overshoot, max t90 ratio, max RMS, max starts).
    """

    motor: GPCSettings
    valve: GPCSettings
    cost: float
    per_model: tuple[float, ...]
    nominal: dict[str, float]
    worst: dict[str, float]
    prediction: PredictionSettings | None = None

    def row(self) -> dict[str, object]:
        """The candidate as a flat table row (``ehb design``'s table and ``--json``)."""
        m, v, p = self.motor, self.valve, self.prediction
        return {"motor_np": m.Np, "motor_nu": m.Nu, "motor_gamma": m.gamma,
                "motor_observer_pole": m.observer_pole,
                "motor_track_ramp_steps": m.track_ramp_steps,
                "motor_track_rate_mpa_s": m.track_rate_mpa_s,
                "valve_np": v.Np, "valve_gamma": v.gamma,
                "prediction_horizon_s": None if p is None else p.horizon_s,
                "prediction_lead_s": None if p is None else p.lead_s,
                "cost": self.cost, "cost_nominal": self.per_model[0],
                "cost_worst": max(self.per_model),
                **{f"nominal_{k}": x for k, x in self.nominal.items()},
                **{f"worst_{k}": x for k, x in self.worst.items()}}


@dataclass(frozen=True)
class DesignResult:
    """What ``ehb design`` found for one set of models.

    ``ranked``: every candidate tried, best first; ``motor``/``valve`` the
    chosen settings (the first's); ``prediction`` the reference prediction the
    controller predicts with (``ehb design --predict``; every candidate was run
    with it).
    """

    models: PlantModels
    ranked: tuple[Candidate, ...]
    uncertainty: tuple[Perturbation, ...]
    maneuvers: tuple[DesignManeuver, ...]
    noise_mpa: float
    fixed: dict[str, float] = field(default_factory=dict)
    prediction: PredictionSettings | None = None

    @property
    def best(self) -> Candidate:
        return self.ranked[0]

    @property
    def motor(self) -> GPCSettings:
        return self.best.motor

    @property
    def valve(self) -> GPCSettings:
        return self.best.valve

    @property
    def chosen_prediction(self) -> PredictionSettings | None:
        """The best candidate's prediction (``--predict``: the searched horizon and lead)."""
        return self.best.prediction

    def controller(self, coast_stop: bool | CoastSettings = False) -> MotorValveController:
        """``gpc-dz`` on the models with the chosen settings (and the prediction, if
        any); ``coast_stop`` adds the coast stop (``ehb.control.coast``; ``True`` or
        its settings)."""
        return gpc_from_models(self.models, dead_zone=True, motor=self.motor, valve=self.valve,
                               prediction=self.chosen_prediction, coast_stop=coast_stop)


class _Evaluator:
    """Scores candidates on the uncertainty set (plants, references, noise prepared once)."""

    def __init__(self, models: PlantModels, uncertainty: Iterable[Perturbation],
                 maneuvers: Iterable[DesignManeuver], noise_mpa: float, seed: int,
                 worst_share: float = W_WORST,
                 prediction: PredictionSettings | None = None) -> None:
        self.worst_share = worst_share
        self.prediction = prediction
        self.models = models
        self.ts = models.motor_model.ts_s
        self.maneuvers = tuple(maneuvers)
        self.plants = [SurrogateArrays.of(perturb(models, p)) for p in uncertainty]
        self.t90_full = [[full_input_t90(sa, m.target_mpa) if m.kind == "step" else math.nan
                          for m in self.maneuvers] for sa in self.plants]
        self.refs = [m.reference(self.ts) for m in self.maneuvers]
        n = max(r.size for r in self.refs)
        rng = np.random.default_rng(seed)
        self.noise = [rng.standard_normal(n) for _ in self.maneuvers]
        self.noise_mpa = noise_mpa

    def score(self, motor: GPCSettings, valve: GPCSettings,
              prediction: PredictionSettings | None = None) -> Candidate:
        pred = prediction if prediction is not None else self.prediction
        # the surrogate's sensor reads the model's pressure with no zero error: the
        # controller scored on it subtracts none (the designed one does, on the plant)
        ctrl = gpc_from_models(replace(self.models, sensor_zero_mpa=0.0), dead_zone=True,
                               motor=motor, valve=valve, prediction=pred)
        cc = pack_controller(ctrl)
        per_model: list[float] = []
        scores: list[list[RunScore]] = []
        for sa, t90s in zip(self.plants, self.t90_full, strict=True):
            row = []
            for m, ref, w, t90f in zip(self.maneuvers, self.refs, self.noise, t90s, strict=True):
                r = run_surrogate(cc, sa, ref, m.y0_mpa, w, self.noise_mpa, RESOLUTION_MPA)
                row.append(run_cost(m, r.y, r.motor_pwm, r.valve_pwm, self.ts, t90f))
            scores.append(row)
            per_model.append(float(np.mean([s.cost for s in row])))
        share = self.worst_share
        cost = (1.0 - share) * float(np.mean(per_model)) + share * max(per_model)
        return Candidate(motor, valve, cost, tuple(per_model), _summary(scores[:1]),
                         _summary(scores), pred)


def _summary(scores: list[list[RunScore]]) -> dict[str, float]:
    runs = [s for row in scores for s in row]

    def worst(key: str) -> float:
        xs = [getattr(s, key) for s in runs if not math.isnan(getattr(s, key))]
        return float(max(xs)) if xs else math.nan

    return {"overshoot_pct": worst("overshoot_pct"), "t90_ratio": worst("t90_ratio"),
            "rms_mpa": worst("rms_mpa"), "motor_starts": float(worst("motor_starts")),
            "valve_switches": float(worst("valve_switches"))}


def _grid(grid: dict[str, tuple[float, ...]], fixed: dict[str, float]) -> list[dict[str, float]]:
    keys = list(grid)
    axes = [(fixed[k],) if k in fixed else grid[k] for k in keys]
    return [dict(zip(keys, vals, strict=True)) for vals in product(*axes)]


def motor_candidates(fixed: dict[str, float] | None = None) -> list[GPCSettings]:
    """The motor settings searched (``fixed`` keys ``Np``/``Nu``/``gamma`` held)."""
    out = []
    for g in _grid(MOTOR_GRID, fixed or {}):
        if g["Nu"] > g["Np"]:
            continue
        out.append(replace(MOTOR_GPC, Np=int(g["Np"]), Nu=int(g["Nu"]), gamma=float(g["gamma"]),
                           observer_pole=float(g["observer_pole"])))
    return out


def valve_candidates() -> list[GPCSettings]:
    """The valve settings searched."""
    return [replace(VALVE_GPC, Np=int(g["Np"]), gamma=float(g["gamma"]))
            for g in _grid(VALVE_GRID, {})]


def design(models: PlantModels, *, np_: int | None = None, nu: int | None = None,
           gamma: float | None = None, noise_mpa: float = NOISE_MPA, seed: int = 0,
           uncertainty: Iterable[Perturbation] = UNCERTAINTY,
           maneuvers: Iterable[DesignManeuver] = DESIGN_MANEUVERS,
           motor_grid: list[GPCSettings] | None = None,
           valve_grid: list[GPCSettings] | None = None,
           progress: Callable[[int, int], None] | None = None,
           worst_share: float = W_WORST,
           prediction: PredictionSettings | None = None, track: bool = False) -> DesignResult:
    """Tune the ``gpc-dz`` pair for ``models`` (module notes).

    Parameters
    ----------
    models : PlantModels
        Both identified stages (``ehb.sim.model_file.load_plant_models``).
    np_, nu, gamma : optional
        Fix the motor channel's Np, Nu or gamma (``--np/--nu/--gamma``).
    noise_mpa : float
        Sensor noise sigma of the surrogate runs (MPa).
    seed : int
        Seed of the surrogate's sensor noise (design runs only).
    uncertainty, maneuvers :
        The uncertainty set and the maneuvers (default: the stated ones).
    motor_grid, valve_grid : list of GPCSettings, optional
        Replace the searched grids (tests; a user's own search).
    progress : callable, optional
        Called with (candidates done, candidates in all).
    worst_share : float
        Share of the worst uncertainty member in a candidate's cost, in [0, 1]
        (the rest: the mean over the set).
    prediction : PredictionSettings, optional
        The reference prediction the designed controller predicts with
        (``ehb.control.prediction``); every candidate runs with it.
    track : bool
        With ``prediction``: last, try the best pair with the motor channel's
        tracking mode (:data:`TRACK_GRID`, ``GPCSettings.track_ramp_steps``),
        ranked by the same cost (``ehb design --predict --track``), its second
        level at most ``Np - 1`` steps on. The other candidates are those of the
        same search without it.

    Returns
    -------
    DesignResult
        Every candidate, ranked by cost; ``.controller()`` builds the best.
    """
    fixed: dict[str, float] = {}
    for key, val in (("Np", np_), ("Nu", nu), ("gamma", gamma)):
        if val is not None:
            fixed[key] = val
    if not 0.0 <= worst_share <= 1.0:
        raise ValueError(f"worst_share must lie in [0, 1], got {worst_share!r}")
    if track and prediction is None:
        raise ValueError("the tracking mode plans from the reference's rate, which only the "
                         "prediction measures: --track needs --predict (track=True needs a "
                         "prediction)")
    if track and nu is not None and nu > 2:
        raise ValueError(f"the tracking mode plans two levels in closed form: it needs "
                         f"Nu <= 2, not --nu {nu}")
    uncertainty = tuple(uncertainty)
    ev = _Evaluator(models, uncertainty, maneuvers, noise_mpa, seed, worst_share, prediction)
    motors = motor_grid if motor_grid is not None else motor_candidates(fixed)
    if not motors:
        raise ValueError(f"no motor setting to search with {fixed}: Nu must not exceed Np")
    valves = valve_grid if valve_grid is not None else valve_candidates()
    preds = ([replace(prediction, horizon_s=float(g["horizon_s"]), lead_s=float(g["lead_s"]))
              for g in _grid(PREDICTION_GRID, {})] if prediction is not None else [])
    tracks = [n for n in TRACK_GRID if n] if track else []
    total = len(motors) + len(valves) + len(preds) + len(tracks)
    tried: dict[tuple[GPCSettings, GPCSettings], Candidate] = {}
    done = 0
    for ms in motors:
        tried[(ms, VALVE_GPC)] = ev.score(ms, VALVE_GPC)
        done += 1
        if progress is not None:
            progress(done, total)
    best_motor = min(tried.values(), key=lambda c: c.cost).motor
    for vs in valves:
        pair = (best_motor, vs)
        if pair not in tried:
            tried[pair] = ev.score(best_motor, vs)
        done += 1
        if progress is not None:
            progress(done, total)
    ranked_so_far = min(tried.values(), key=lambda c: c.cost)
    others: list[Candidate] = []
    for ps in preds:                     # then the prediction's horizon and lead
        if ps != prediction:
            others.append(ev.score(ranked_so_far.motor, ranked_so_far.valve, ps))
        done += 1
        if progress is not None:
            progress(done, total)
    best = min([*tried.values(), *others], key=lambda c: c.cost)
    for n in tracks:                     # then the motor channel's tracking mode
        # its second level inside the horizon: at most Np - 1 steps on (Np >= 2 here)
        n_in = min(n, best.motor.Np - 1)
        if n_in >= 1:
            others.append(ev.score(replace(best.motor, track_ramp_steps=n_in), best.valve,
                                   best.prediction))
        done += 1
        if progress is not None:
            progress(done, total)
    ranked = tuple(sorted([*tried.values(), *others], key=lambda c: c.cost))
    return DesignResult(models, ranked, uncertainty, ev.maneuvers, noise_mpa, fixed, prediction)
