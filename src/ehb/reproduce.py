"""The built-in experiment suite behind ``ehb reproduce``.

For now it runs every maneuver with the baseline controllers (``pid`` and
``pid-dz``) on the built-in plant and writes one PNG per maneuver, the time
series, ``results.json`` with every metric, and a summary table. The paper's
figures join this suite as their issues land.

One experiment failing does not lose the others: its error is recorded in
``results.json`` and the exit status is non-zero.
"""

from __future__ import annotations

import sys
import time
import traceback
from pathlib import Path
from typing import Any

from ehb import __version__
from ehb.io import write_csv, write_json
from ehb.params import PlantParams
from ehb.plot import plot_runs, save
from ehb.sim.controllers import make_controller
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import MANEUVERS, make_maneuver
from ehb.sim.metrics import compute_metrics

SUITE_CONTROLLERS = ("pid", "pid-dz")
SUMMARY_KEYS = ("overshoot_mpa", "rms_error_mpa", "motor_starts", "valve_switches", "energy_j")


def run_suite(out: Path, params: PlantParams, *, quick: bool = False, quiet: bool = False) -> int:
    """Run the suite into ``out``; 0 when every experiment ran, 1 otherwise."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"ehb_version": __version__, "quick": quick, "experiments": {}}
    failed = []
    t_start = time.perf_counter()
    names = list(MANEUVERS)
    for i, name in enumerate(names, 1):
        t0 = time.perf_counter()
        entry: dict[str, Any] = {}
        try:
            maneuver = make_maneuver(name, duration_s=3.0 if quick else None)
            runs = []
            for ctl_name in SUITE_CONTROLLERS:
                result = simulate(maneuver, make_controller(ctl_name, params), params)
                entry[ctl_name] = compute_metrics(result, maneuver).to_dict()
                write_csv(out / f"{name}-{ctl_name}.csv", result.to_columns())
                runs.append(result)
            fig = save(plot_runs(runs, f"{name}: {maneuver.description}"), out / f"{name}.png")
            entry["figure"] = fig.name
        except Exception as exc:  # one experiment's failure must not lose the others
            entry = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            failed.append(name)
        results["experiments"][name] = entry
        if not quiet:
            status = "FAILED" if "error" in entry else "ok"
            print(f"[{i}/{len(names)}] {name:14s} {status} ({time.perf_counter() - t0:.2f} s)",
                  file=sys.stderr)
    results["wall_time_s"] = time.perf_counter() - t_start
    write_json(out / "results.json", results)
    if not quiet:
        _summary(results["experiments"])
        print(f"\nresults in {out}/ (results.json, one PNG per maneuver)")
    if failed:
        print(f"failed experiments: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _summary(experiments: dict[str, Any]) -> None:
    print(f"\n{'maneuver':14s} {'controller':10s} " + " ".join(f"{k:>15s}" for k in SUMMARY_KEYS))
    for name, entry in experiments.items():
        if "error" in entry:
            print(f"{name:14s} FAILED: {entry['error']}")
            continue
        for ctl in SUITE_CONTROLLERS:
            row = entry[ctl]
            cells = []
            for k in SUMMARY_KEYS:
                v = row[k]
                cells.append(f"{'-' if v is None else f'{v:.3g}':>15s}")
            print(f"{name:14s} {ctl:10s} " + " ".join(cells))
