"""What one parameter variant of a GPC sweep costs before its runs, part by part.

A sweep identifies each variant's GPC models once (``identified_models``:
the virtual bench, both stages, the model file's text and back), designs its
controllers and computes the time-optimal t90 of its step; then it runs. This
prints each part in the thread's CPU time (the fastest of ``--repeat``, so
that other jobs on the machine count little), the fast path next to the
readable one it replaced where there is one (``run_bench(compiled=False)``,
``time_optimal_t90(compiled=False)``), and the runs of the default sweep's
variant (``step`` and ``track`` with ``pid-dz`` and ``gpc-dz``) for scale.

Usage: ``python bench/ident_speed.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.ident.modelfile import (
    dataset_sha256,
    model_file_from_results,
    models_toml,
    parse_models,
    provenance_of,
)
from ehb.params import PlantParams
from ehb.plant.nominal import _compute_valve_map
from ehb.sim.batch import RunSpec, run_batch
from ehb.sim.controllers import gpc_from_models, identified_models
from ehb.sim.limits import time_optimal_t90
from ehb.sim.model_file import plant_models


def _cpu(fn: Callable[[], object], repeat: int) -> float:
    """The fastest of ``repeat`` calls of ``fn`` in this thread's CPU time (s)."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        c0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - c0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args()
    p = PlantParams().replace(wheel={"bulk_modulus_pa": 1.3e8})
    ds = run_bench(p, BenchSettings(seed=0))
    sp, sd = identify_pressurize(ds), identify_depressurize(ds)
    models = identified_models(p)

    def model_file() -> object:      # identified_models' round trip through the file's text
        prov = provenance_of(None, 1.0 / ds.dt_s, source="virtual bench (seed 0)",
                             sha256=dataset_sha256(ds))
        text = models_toml(model_file_from_results([sp, sd], prov))
        return plant_models(parse_models(text, "virtual bench model file (seed 0)"))

    print(f"one variant's set-up, CPU ms (fastest of {a.repeat}); bench record "
          f"{ds.t.size} ticks = {ds.t[-1]:.1f} plant-s")
    parts: list[tuple[str, Callable[[], object], Callable[[], object] | None]] = [
        ("virtual bench, run_bench", lambda: run_bench(p),
         lambda: run_bench(p, compiled=False)),
        ("identify_pressurize", lambda: identify_pressurize(ds), None),
        ("identify_depressurize", lambda: identify_depressurize(ds), None),
        ("model file: sha256, text, parse (identified_models)", model_file, None),
        ("identified_models, all of the above", lambda: identified_models.__wrapped__(p),
         None),
        ("time_optimal_t90 (8 MPa)", lambda: time_optimal_t90(p, 8.0),
         lambda: time_optimal_t90(p, 8.0, compiled=False)),
        ("valve map of the PID (plant.nominal, uncached)", lambda: _compute_valve_map(p, 101),
         None),
        ("gpc-dz design (gpc_from_models)", lambda: gpc_from_models(models, True), None),
    ]
    print(f"  {'part':56s} {'fast':>8s} {'readable':>9s}")
    total = 0.0
    for name, fast, slow in parts:
        t = _cpu(fast, a.repeat)
        if not name.startswith("identified_models"):
            total += t
        ts = f"{_cpu(slow, max(2, a.repeat // 2)) * 1e3:9.2f}" if slow is not None else ""
        print(f"  {name:56s} {t * 1e3:8.2f} {ts}")
    runs = [RunSpec(p, m, c, seed=1) for m in ("step", "track") for c in ("pid-dz", "gpc-dz")]
    t_runs = _cpu(lambda: run_batch(runs), a.repeat)      # identified, t90 cached: runs only
    plant_s = sum(r.plant_s for r in run_batch(runs))
    print(f"  {'the 4 runs (step, track x pid-dz, gpc-dz), metrics incl.':56s} "
          f"{t_runs * 1e3:8.2f}")
    print(f"set-up {total * 1e3:.1f} ms + runs {t_runs * 1e3:.1f} ms for {plant_s:g} plant-s: "
          f"{plant_s / (total + t_runs):.0f} plant-s per CPU s for this variant "
          f"(runs alone {plant_s / t_runs:.0f})")


if __name__ == "__main__":
    main()
