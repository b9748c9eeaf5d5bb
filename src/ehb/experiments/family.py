"""The family benchmark: the whole chain on held-out plant variants, ten controllers.

For each variant ``i`` of ``ehb.plant.family.sample("wide", N, split="eval")``
(evaluation seeds: the benchmark judges on these only; ``split="design"`` runs
the same chain on the variants to tune on, ``bench/family.py --split design``)
:func:`run_variant` runs what a user with that unit would:

1. the virtual bench on the variant, the paper's plan with the coast runs
   (``run_bench(params, BenchSettings(seed=i, **COAST_RUNS))``);
2. identification of both stages (``identify_pressurize``, ``identify_depressurize``
   -> ``PlantModels.from_stages``);
3. the design on those models (``ehb.design.design(models).controller()``),
   and the physical parameters fitted to the same record
   (``ehb.ident.physical.fit_physical``) for ``pmpc (fitted)``;
4. the runs: every maneuver of :func:`~ehb.experiments.family_maneuvers.maneuver_set`
   with the ten controllers of ``ehb.experiments.family_controllers`` (the
   pair of step 3 as designed, with reference prediction, the coast stop, its
   full rise and the tracking mode; the physical-model predictive controller;
   the shipped GPC, ``pid-dz`` and the relay)
   on the variant's physical plant, sensor noise seed ``RUN_SEED_OFFSET + i``
   (never the bench record's noise).

Runs go through the compiled loop (``ehb.sim.compiled.run_compiled``) where
the controller has a compiled twin, else through ``ehb.sim.simulate``: the two
give the same numbers (``tests/test_compiled_loop.py``).

:func:`aggregate` gives p50/p95/max over variants per (controller, maneuver,
metric), leaving out ramps a variant cannot physically follow (counted apart);
``ehb.experiments.family_table`` formats it. :func:`run_family` spreads the
variants over a dask cluster (local or ``--scheduler``), one task per variant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ehb.control.base import Controller
from ehb.experiments.family_controllers import (  # noqa: F401 - the names stay importable here
    BOTH,
    CONTROLLERS,
    DESIGNED,
    DESIGNS,
    FROM_RECORD,
    PHYSICAL,
    PREDICTING,
    RISING,
    SHIPPED,
    STOPPING,
    TRACKING,
    build_controllers,
    designed_controller,
    designed_controllers,
    error_text,
)
from ehb.experiments.family_maneuvers import (
    METRICS,
    FamilyManeuver,
    cannot_follow,
    full_pwm_slope,
    full_pwm_time_s,
    maneuver_set,
    run_metrics,
)
from ehb.params import PlantParams
from ehb.plant import Plant
from ehb.plant.family import variant
from ehb.results import SimResult
from ehb.sim.controllers import PlantModels

FAMILY = "wide"
#: the benchmark judges: it runs evaluation variants only
SPLIT = "eval"
#: the closed-loop runs' sensor-noise seed is this plus the variant index
#: (the bench record of variant i is seeded with i)
RUN_SEED_OFFSET = 1000


@dataclass(frozen=True)
class VariantRun:
    """What one variant gave.

    Attributes
    ----------
    index : int
        The variant's index in the ``"eval"`` split.
    draws : dict
        Its draws (``ehb.plant.family.Variant.draws``).
    slope_mpa_s : float
        Its full-PWM slope over 1-9 MPa (``family_maneuvers.full_pwm_slope``).
    t90_full_s : dict
        Full-PWM t90 per step key (``"step-5"`` ...), ``inf`` if unreachable.
    cannot_follow : dict
        Per ramp key: whether the variant's full-PWM slope is below the ramp's rate.
    metrics : dict
        ``metrics[controller][maneuver][metric]``, the values of ``run_metrics``.
    errors : dict
        ``"controller"`` or ``"controller/maneuver"`` -> one-line error, for
        what failed (its metrics are missing).
    """

    index: int
    draws: dict[str, float]
    slope_mpa_s: float
    t90_full_s: dict[str, float]
    cannot_follow: dict[str, bool]
    metrics: dict[str, dict[str, dict[str, float]]]
    errors: dict[str, str] = field(default_factory=dict)


def _simulate(fm: FamilyManeuver, controller: Controller, params: PlantParams, plant: Plant,
              seed: int) -> SimResult:
    """One run: the compiled loop where the controller has a twin, else ``simulate``."""
    from ehb.control.compiled import pack_controller
    from ehb.sim.compiled import LOOP_COMPILED, run_compiled
    from ehb.sim.loop import simulate

    if LOOP_COMPILED:
        try:
            cc = pack_controller(controller)
        except ValueError:          # no compiled twin (the relay, Nu > 2, preview)
            cc = None
        if cc is not None:
            return run_compiled(fm.maneuver, cc, plant, seed, controller.name)
    return simulate(fm.maneuver, controller, params, seed=seed, plant=plant)


def run_variant(index: int, family: str = FAMILY,
                maneuvers: Sequence[FamilyManeuver] | None = None,
                controllers: Sequence[str] = CONTROLLERS,
                split: str = SPLIT) -> VariantRun:
    """The whole chain on variant ``index`` of ``family``'s ``split`` (module notes).

    Parameters
    ----------
    index : int
        Variant index in ``split`` (the bench record's seed too).
    family : str
        A family of ``ehb.plant.family.FAMILIES``.
    maneuvers : sequence of FamilyManeuver, optional
        Default: the whole ``maneuver_set()``.
    controllers : sequence of str
        A subset of ``CONTROLLERS``.
    split : str
        ``"eval"`` (default): the held-out variants the benchmark judges on.
        ``"design"``: the variants to tune on, the same chain and numbers, for
        choosing a setting without looking at the held-out ones.

    Returns
    -------
    VariantRun
        A failure (identification, design, a run) is recorded in ``errors``;
        what does not depend on it is still run.
    """
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"unknown benchmark controller(s) {unknown}; known: "
                         f"{', '.join(CONTROLLERS)}")
    from ehb.ident.bench import COAST_RUNS, BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize

    v = variant(family, index, split=split)
    params = v.params
    mans = tuple(maneuvers) if maneuvers is not None else maneuver_set()
    errors: dict[str, str] = {}
    models: PlantModels | None = None
    ds = None
    if any(name in controllers for name in FROM_RECORD):
        try:
            ds = run_bench(params, BenchSettings(seed=index, **COAST_RUNS))  # the bench
        except Exception as exc:  # noqa: BLE001 - recorded; the fixed controllers go on
            for name in FROM_RECORD:
                if name in controllers:
                    errors[name] = f"bench failed: {error_text(exc)}"
    if ds is not None and any(name in controllers for name in DESIGNS):
        try:
            models = PlantModels.from_stages(identify_pressurize(ds),      # identification
                                             identify_depressurize(ds))
        except Exception as exc:  # noqa: BLE001 - recorded; the others go on
            for name in DESIGNS:
                if name in controllers:
                    errors[name] = f"identification failed: {error_text(exc)}"
    built = build_controllers(params, models, controllers, errors, ds)     # the design
    t90_full = {fm.key: full_pwm_time_s(params, 0.9 * fm.t90_target_mpa)
                for fm in mans if fm.t90_target_mpa is not None}
    slope = full_pwm_slope(params)
    plant = Plant(params)
    seed = RUN_SEED_OFFSET + index
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    for name in controllers:
        ctrl = built.get(name)
        if ctrl is None:
            continue
        per: dict[str, dict[str, float]] = {}
        # what this controller reads: the sensor's zero error (it clips at 0) less the
        # zero it subtracts (a zero below 0 is not always seen at rest; §29)
        offset = params.sensor.pressure_offset_mpa
        zero = float(getattr(ctrl, "sensor_zero_mpa", 0.0))
        for fm in mans:                                                    # the runs
            try:
                result = _simulate(fm, ctrl, params, plant, seed)
                if not np.all(np.isfinite(result.pressure)):
                    raise FloatingPointError("numeric blow-up: the pressure is not finite")
                per[fm.key] = run_metrics(result, fm, t90_full.get(fm.key), offset, zero)
            except Exception as exc:  # noqa: BLE001 - recorded, the benchmark goes on
                errors[f"{name}/{fm.key}"] = error_text(exc)
        metrics[name] = per
    return VariantRun(index, dict(v.draws), slope, t90_full,
                      {fm.key: cannot_follow(slope, fm) for fm in mans
                       if fm.ramp_rate_mpa_s is not None},
                      metrics, errors)


def _failed(index: int, exc: BaseException) -> VariantRun:
    """A variant whose task failed as a whole: no numbers, the error under ``"variant"``."""
    return VariantRun(index, {}, math.nan, {}, {}, {}, {"variant": error_text(exc)})


def run_family(n_variants: int, workers: int = 1, family: str = FAMILY,
               maneuvers: Sequence[FamilyManeuver] | None = None,
               progress: Callable[[VariantRun], None] | None = None,
               scheduler: str | None = None, split: str = SPLIT) -> list[VariantRun]:
    """:func:`run_variant` on variants ``0 .. n_variants - 1`` of ``split`` (default
    the evaluation split), in index order.

    ``workers > 1`` runs one task per variant on a local dask cluster of that
    many worker processes (the engine of ``ehb sweep``), ``scheduler``
    (``tcp://HOST:8786``) on an existing dask.distributed cluster instead;
    ``progress`` is called with each variant as it is done. A task that fails
    as a whole (a worker lost more often than dask retries) loses its variant
    only: it is recorded with the error under ``"variant"``.
    """
    if isinstance(n_variants, bool) or not isinstance(n_variants, int) or n_variants < 1:
        raise ValueError(f"the number of variants must be a whole number >= 1, "
                         f"got {n_variants!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    variant(family, 0, split=split)                 # an unknown family or split fails here
    out: dict[int, VariantRun] = {}
    if workers == 1 and scheduler is None:
        for i in range(n_variants):
            try:
                out[i] = run_variant(i, family, maneuvers, split=split)
            except Exception as exc:  # noqa: BLE001 - recorded, the other variants go on
                out[i] = _failed(i, exc)
            if progress is not None:
                progress(out[i])
        return [out[i] for i in range(n_variants)]
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        # loopback only; the dashboard on a free port, not a fixed one another holds
        cluster = LocalCluster(n_workers=min(workers, n_variants), threads_per_worker=1,
                               processes=True, host="127.0.0.1", dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="30s")
        client.wait_for_workers(1, timeout=60)
    try:
        futures = {client.submit(run_variant, i, family, maneuvers, split=split, pure=False): i
                   for i in range(n_variants)}
        for fut in as_completed(futures):
            try:
                r = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker loses one variant
                r = _failed(futures[fut], exc)
            out[r.index] = r
            if progress is not None:
                progress(r)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return [out[i] for i in range(n_variants)]


@dataclass(frozen=True)
class Stat:
    """p50, p95 and max over variants of one (controller, maneuver, metric).

    ``n`` values went in; ``excluded`` variants could not follow (ramps);
    ``missing`` variants have no value (the run failed). ``nan`` without values.
    """

    p50: float
    p95: float
    max: float
    n: int
    excluded: int = 0
    missing: int = 0


def stat(values: Sequence[float], excluded: int = 0, missing: int = 0) -> Stat:
    """p50/p95/max of ``values`` (``numpy.percentile``, linear); ``inf`` stays ``inf``."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return Stat(math.nan, math.nan, math.nan, 0, excluded, missing)
    with np.errstate(invalid="ignore"):          # inf - inf inside the interpolation
        p50, p95 = (float(q) for q in np.percentile(x, [50.0, 95.0]))
    # between two infinite values numpy's interpolation gives nan: it is inf
    p50, p95 = (math.inf if math.isnan(q) else q for q in (p50, p95))
    return Stat(p50, p95, float(np.max(x)), int(x.size), excluded, missing)


Table = dict[str, dict[str, dict[str, Stat]]]


def aggregate(runs: Sequence[VariantRun],
              maneuvers: Sequence[FamilyManeuver] | None = None) -> Table:
    """``table[controller][maneuver][metric]``: the :class:`Stat` over variants.

    Not-applicable values (``nan``) are left out; on a ramp, variants that
    cannot follow it are left out and counted in ``excluded``.
    """
    mans = tuple(maneuvers) if maneuvers is not None else maneuver_set()
    table: Table = {}
    for name in CONTROLLERS:
        if not any(name in r.metrics for r in runs):
            continue
        per: dict[str, dict[str, Stat]] = {}
        for fm in mans:
            follow = [r for r in runs if not r.cannot_follow.get(fm.key, False)]
            excluded = len(runs) - len(follow)
            have = [r.metrics[name][fm.key] for r in follow
                    if fm.key in r.metrics.get(name, {})]
            missing = len(follow) - len(have)
            # a run without a metric (one saved before it was added) counts as missing it
            per[fm.key] = {m: stat([h[m] for h in have if not math.isnan(h.get(m, math.nan))],
                                   excluded, missing + sum(m not in h for h in have))
                           for m in METRICS}
        table[name] = per
    return table


def cannot_follow_counts(runs: Sequence[VariantRun]) -> dict[str, int]:
    """Per ramp: how many variants cannot follow it."""
    keys = sorted({k for r in runs for k in r.cannot_follow},
                  key=lambda k: float(k.split("-")[1]))
    return {k: sum(r.cannot_follow.get(k, False) for r in runs) for k in keys}

