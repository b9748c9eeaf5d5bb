"""Does online adaptation help on the plant family? (issue 13, self-tuning)

On variants of the ``wide`` family (default: the ``design`` split, the
variants to study on, never the held-out ones the family benchmark judges),
the chain of ``bench/family.py``: the virtual bench, identification of both
stages, and ``ehb design`` with reference prediction. Three motor channels then
run the same maneuvers behind the same supervisor, valve channel and maps:

``fixed``
    the designed predicting pair as designed (``gpc-dz+pred (designed)``);
``ffrls``
    its motor channel a :class:`ehb.control.selftuning.SelfTuningGPC` (FFRLS on
    all four ARX parameters, lambda 0.999, with the safeguards of
    docs/model.md §15), started from the identified model;
``gain``
    its motor channel a GPC that adapts the input gain only (``b -> k b``), the
    one quantity closed-loop data excite well: an FFRLS
    (:class:`ehb.rls.FFRLS`, lambda ``--gain-lambda``) on the one-parameter
    regression ``A(q) z(k) = k * B(q) u(k - 1 - d)``, ``k`` kept in
    ``[0.5, 2]``, the predictor rebuilt every 5 updates.

The controller object of each is kept over the maneuvers (what a unit learns
stays learnt), in the order of ``ehb.experiments.family_maneuvers.maneuver_set``.
Prints, per maneuver, the p95 over variants of the RMS error after 1 s, the
overshoot and the motor starts of each, and the estimators' counters.

Usage: ``python bench/adaptation.py [--variants N] [--split design|eval]
[--workers W] [--gain-lambda L] [--maneuvers KEY,KEY,...]``
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ehb.control.gpc import GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.control.selftuning import SelfTuningGPC
from ehb.lti import ARXModel
from ehb.maps import OutputMap
from ehb.plant import Plant
from ehb.plant.family import variant
from ehb.rls import FFRLS

KINDS = ("fixed", "ffrls", "gain")
DEFAULT_MANEUVERS = ("step-5", "step-8", "step-12", "ramp-10", "sine-1hz", "sine",
                     "pedal-slow-apply")
COLUMNS = ("rms_after_1s_mpa", "overshoot_pct", "motor_starts")


class GainTuningGPC(SelfTuningGPC):
    """A GPC whose input gain ``k`` (``b -> k b``) a one-parameter FFRLS follows.

    ``A(q) z(k) = k B(q) u(k-1-d)``: the regressor is ``psi = B(q) u(k-1-d)``
    with the identified ``b``, the target ``A(q) z(k)`` with the identified
    ``a``. An update needs a pressure above 0.3 MPa and ``|psi| > 1e-4``. The
    signal history and the step are ``SelfTuningGPC``'s; only what is learnt
    differs.
    """

    def __init__(self, model: ARXModel, settings: GPCSettings, output_map: OutputMap | None,
                 lambda_f: float, every: int = 5, band: tuple[float, float] = (0.5, 2.0)) -> None:
        super().__init__(model, settings, output_map=output_map)
        self.estimator = FFRLS(np.array([1.0]), lambda_f=lambda_f, P0=1.0, trace_max=10.0)
        self.every, self.band = every, band

    @property
    def k(self) -> float:
        return float(self.estimator.theta[0])

    def _learn(self, pressure_mpa: float, y: float) -> None:
        m = self.stored
        na, nb, d = m.na, m.nb, m.delay_samples
        hy, hu = self._hist_y, self._hist_u
        if len(hy) < na or len(hu) < nb + d + 1 or pressure_mpa < 0.3:
            return
        target = y + sum(float(m.a[i]) * hy[-1 - i] for i in range(na))
        psi = sum(float(m.b[j]) * hu[-1 - d - j] for j in range(nb))
        if abs(psi) < 1e-4:
            return
        self.estimator.update(np.array([psi]), target)
        lo, hi = self.band
        self.estimator.theta[0] = min(max(self.estimator.theta[0], lo), hi)
        self.accepted += 1
        self._since_recompute += 1
        if self._since_recompute >= self.every:
            self._since_recompute = 0
            theta = np.concatenate([np.asarray(m.a, float), self.k * np.asarray(m.b, float)])
            self.set_model(ARXModel.from_theta(theta, na, d, m.ts_s))


def _with_motor(c, motor):  # noqa: ANN001, ANN202 - a MotorValveController
    """The pair ``c`` with ``motor`` as its motor channel, built anew by the constructor
    (which sets the channels' rate horizon and what depends on the motor)."""
    from ehb.control.split import MotorValveController

    return MotorValveController(motor, c.valve, c.supervisor, c.motor_map, c.valve_map,
                                c.name, c.motor_idle_at_dead_zone, c.prediction, c.coast_stop,
                                c.sensor_zero_mpa)


def run_one(args: tuple[int, str, float, tuple[str, ...]]) -> dict:
    """Variant ``index`` of ``split``: the metrics of each kind per maneuver, and counters."""
    from ehb.design import design
    from ehb.experiments.family import RUN_SEED_OFFSET
    from ehb.experiments.family_maneuvers import full_pwm_time_s, maneuver_set, run_metrics
    from ehb.ident.bench import COAST_RUNS, BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.sim.controllers import PlantModels, gpc_from_models
    from ehb.sim.loop import simulate

    index, split, gain_lambda, keys = args
    v = variant("wide", index, split=split)
    ds = run_bench(v.params, BenchSettings(seed=index, **COAST_RUNS))   # as bench/family.py
    models = PlantModels.from_stages(identify_pressurize(ds), identify_depressurize(ds))
    dr = design(models, prediction=PredictionSettings())
    built = {}
    for kind in KINDS:
        c = dr.controller()
        m = c.motor
        if kind == "ffrls":                # stgpc-dz on the designed settings
            c = gpc_from_models(models, dead_zone=True, self_tuning=True, motor=dr.motor,
                                valve=dr.valve, prediction=dr.chosen_prediction)
        elif kind == "gain":
            c = _with_motor(c, GainTuningGPC(m.model, m.settings, m.output_map, gain_lambda))
        built[kind] = c
    mans = [fm for fm in maneuver_set() if fm.key in keys]
    plant = Plant(v.params)
    out: dict = {"index": index, "metrics": {k: {} for k in KINDS}}
    for kind, c in built.items():
        for fm in mans:
            t90 = (full_pwm_time_s(v.params, 0.9 * fm.t90_target_mpa)
                   if fm.t90_target_mpa is not None else None)
            res = simulate(fm.maneuver, c, v.params, seed=RUN_SEED_OFFSET + index, plant=plant)
            out["metrics"][kind][fm.key] = run_metrics(res, fm, t90)
    ff, ga = built["ffrls"].motor, built["gain"].motor
    out["ffrls"] = (ff.accepted, ff.rejected, ff.skipped)
    out["gain"] = (ga.accepted, ga.k)
    return out


def _p95(values: list[float]) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.nanpercentile(a, 95)) if np.any(np.isfinite(a)) else math.nan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=12)
    ap.add_argument("--split", choices=("design", "eval"), default="design")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--gain-lambda", type=float, default=0.995)
    ap.add_argument("--maneuvers", default=",".join(DEFAULT_MANEUVERS))
    args = ap.parse_args(argv)
    from ehb.experiments.family_maneuvers import maneuver_set

    known = [fm.key for fm in maneuver_set()]
    keys = tuple(k for k in args.maneuvers.split(",") if k)
    unknown = [k for k in keys if k not in known]
    if unknown:
        ap.error(f"unknown maneuver(s) {unknown}; known: {', '.join(known)}")
    if not 0.9 <= args.gain_lambda <= 1.0:
        ap.error(f"--gain-lambda must lie in [0.9, 1], got {args.gain_lambda}")
    t0 = time.perf_counter()
    jobs = [(i, args.split, args.gain_lambda, keys) for i in range(args.variants)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            runs = list(pool.map(run_one, jobs))
    else:
        runs = [run_one(j) for j in jobs]
    print(f"online adaptation, {args.variants} variants of 'wide', '{args.split}' split"
          + (" (for study, not the held-out judgement)" if args.split == "design" else ""))
    print(f"p95 over variants: RMS error after 1 s (MPa) / overshoot (% of step) / "
          f"motor starts; fixed -> ffrls -> gain (lambda {args.gain_lambda:g})")
    for key in keys:
        cells = []
        for col in COLUMNS:
            vals = [_p95([r["metrics"][k][key][col] for r in runs]) for k in KINDS]
            cells.append(" -> ".join("-" if math.isnan(x) else f"{x:.2f}" for x in vals))
        print(f"  {key:17s} rms {cells[0]:22s} | overshoot {cells[1]:22s} | starts {cells[2]}")
    print("estimators per variant: ffrls accepted/rejected/skipped; gain updates and final k")
    for r in runs:
        a, rj, sk = r["ffrls"]
        n, k = r["gain"]
        print(f"  variant {r['index']:2d}: ffrls {a}/{rj}/{sk}; gain {n} updates, k = {k:.3f}")
    print(f"{time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores "
          f"({platform.processor() or platform.machine()}), "
          f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
