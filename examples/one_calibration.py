"""One calibration on many units: a GPC tuned on one plant, judged on others.

A production brake controller is calibrated once, on one unit, and has to
hold on every other unit off the line. This script does that with ehb's batch
engine (what ``ehb sweep --models`` runs):

1. the virtual bench on the built-in plant and identification of both stages
   (``identified_models``: the model file ``ehb identify --bench`` writes);
2. that calibration, ``Calibration(models)``, given to the ``gpc-dz`` runs of
   12 evaluation variants of the ``wide`` family (``ehb.plant.family``: other
   motors, fluids, calipers, delays and supply voltages; the seeds the family
   benchmark evaluates on, none of them used to tune anything here);
3. beside it, the same variants each calibrated on its own bench record (the
   runs without a calibration identify every set), and ``pid-dz``;
4. the 8 MPa step and the ``track`` maneuver on each, with the metrics of
   ``ehb simulate --json``; printed as the median and worst case over the units.

Run: ``python examples/one_calibration.py`` (about 10 s).
"""

from __future__ import annotations

import numpy as np

from ehb.params import PlantParams
from ehb.plant.family import sample
from ehb.sim.batch import Calibration, RunSpec, run_batch
from ehb.sim.controllers import identified_models
from ehb.sim.limits import time_optimal_t90

N_UNITS = 12

calibration = Calibration(identified_models(PlantParams()))
units = sample("wide", N_UNITS, split="eval")
how = {"gpc-dz, one calibration": ("gpc-dz", calibration),
       "gpc-dz, each unit its own": ("gpc-dz", None),
       "pid-dz": ("pid-dz", None)}
specs = [RunSpec(u.params, maneuver, controller, seed=1000 + u.index, calibration=cal)
         for u in units for maneuver in ("step", "track") for controller, cal in how.values()]
results = iter(run_batch(specs))
table: dict[tuple[str, str], list[dict[str, object]]] = {}
for u in units:
    for maneuver in ("step", "track"):
        for name in how:
            res = next(results)
            if not res.ok:
                raise SystemExit(f"unit {u.index}, {maneuver}, {name}: {res.error}")
            table.setdefault((name, maneuver), []).append(res.metrics)
t90_full = np.array([time_optimal_t90(u.params, 8.0) for u in units])


def spread(values: list[float]) -> str:
    x = np.asarray(values, dtype=float)
    return f"median {np.median(x):.2f}, worst {np.max(x):.2f}"


def value(metrics: dict[str, object], key: str, missing: float) -> float:
    """A metric as a float; ``missing`` where it does not apply (``None``)."""
    v = metrics[key]
    return float(v) if isinstance(v, (int, float)) else missing


print(f"{N_UNITS} units of the wide family (evaluation seeds), each run with sensor noise")
for name in how:
    step, track = table[name, "step"], table[name, "track"]
    overshoot = [value(m, "overshoot_pct", 0.0) for m in step]       # None: never past it
    t90 = np.array([value(m, "t90_s", np.inf) for m in step]) / t90_full
    rms = [value(m, "rms_error_mpa", np.nan) for m in track]
    starts = [value(m, "motor_starts", np.nan) for m in track]
    print(f"{name}: 8 MPa step overshoot % {spread(overshoot)}; t90 / full-PWM t90 "
          f"{spread(list(t90))}; track RMS error MPa {spread(rms)}; track motor starts "
          f"{spread(starts)}")
