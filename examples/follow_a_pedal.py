"""Following a moving reference: the GPC's tracking mode on a unit it was not tuned on.

A driver's pedal never gives the future, and a GPC designed to land steps
without overshoot trails a moving reference. This script takes one unit of
the ``wide`` family (evaluation variant 0: seeds never used to tune anything)
through the user's path and compares two designs of its GPC pair:

1. the virtual bench on the unit and identification of both stages
   (``run_bench``, ``identify_pressurize``/``identify_depressurize``: what
   ``ehb identify --bench --params unit.toml`` does);
2. ``ehb design --predict`` (``design(models, prediction=...)``) and
   ``ehb design --predict --track`` (``track=True``: the motor channel's
   tracking mode tried last, kept where the design's cost falls;
   docs/model.md §25);
3. both on the unit's physical plant: a 5 MPa step (the mode must not touch
   it), the 0.5 Hz ``sine``, a 10 MPa/s ramp and the slow pedal apply, with
   the metrics ``ehb simulate --json`` prints.

Run: ``python examples/follow_a_pedal.py`` (about 15 s).
"""

from __future__ import annotations

import numpy as np

from ehb.control.prediction import PredictionSettings
from ehb.design import design
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.plant.family import variant
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import PlantModels

unit = variant("wide", 0, split="eval")
record = run_bench(unit.params, BenchSettings(seed=0))
models = PlantModels.from_stages(identify_pressurize(record), identify_depressurize(record))
designs = {"--predict": design(models, prediction=PredictionSettings()),
           "--predict --track": design(models, prediction=PredictionSettings(), track=True)}
for flags, result in designs.items():
    m = result.motor
    print(f"ehb design {flags}: motor Np={m.Np} Nu={m.Nu} gamma={m.gamma:g}, "
          f"tracking mode {m.track_ramp_steps} steps, cost {result.best.cost:.3f}")

ramp = make_maneuver("ramp")          # up at 10 MPa/s, hold, down
for name in ("step", "sine", "ramp", "pedal-slow-apply"):
    maneuver = make_maneuver(name)
    for flags, result in designs.items():
        run = simulate(maneuver, result.controller(), unit.params, seed=1000)
        met = compute_metrics(run, maneuver)
        late = run.t >= 1.0
        rms = float(np.sqrt(np.mean((run.pressure[late] - run.pressure_ref[late]) ** 2)))
        over = "-" if met.overshoot_pct is None else f"{met.overshoot_pct:.1f} %"
        print(f"{name:17s} {flags:18s} RMS error after 1 s {rms:.3f} MPa, overshoot {over}, "
              f"motor starts {met.motor_starts}, valve openings {met.valve_switches}")
