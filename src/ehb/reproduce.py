"""The experiments behind ``ehb reproduce``.

* ``suite``: every maneuver with the PID and GPC controllers, one PNG each;
* the paper's identification figures (5-8, ``ehb.experiments.ident_figures``),
  pedal figures (10-16, 24-27, ``ehb.experiments.pedal_figures``)
  and controller figures (18-23, ``ehb.experiments.gpc_figures``), each with
  its claims judged from the run;
* ``family``: the family benchmark on a few held-out plant variants
  (``ehb.experiments.family_figure``; ``bench/family.py`` runs 50).

Everything measured goes to ``results.json``: per experiment its numbers and
files, and a flat list of claims with the paper's statement, the measured value
and pass or fail; ``index.html`` shows it all with the figures. One experiment
failing does not lose the others: its error is recorded in both and the exit
status is non-zero.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ehb import __version__
from ehb.experiments import family_figure, gpc_figures, ident_figures, pedal_figures
from ehb.experiments.claims import Experiment
from ehb.io import write_csv, write_json
from ehb.params import PlantParams
from ehb.plot import plot_runs, save
from ehb.report_html import write_report
from ehb.sim.controllers import make_controller
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import MANEUVERS, make_maneuver
from ehb.sim.metrics import compute_metrics

SUITE_CONTROLLERS = ("pid", "pid-dz", "gpc-dz")
SUMMARY_KEYS = ("overshoot_mpa", "rms_error_mpa", "motor_starts", "valve_switches", "energy_j")


def suite(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Every maneuver with the baseline and GPC controllers."""
    exp = Experiment("suite", "all maneuvers with PID, PID + dead zone and GPC + dead zone")
    for name in MANEUVERS:
        maneuver = make_maneuver(name, duration_s=3.0 if quick else None)
        runs = []
        entry: dict[str, Any] = {}
        for ctl_name in SUITE_CONTROLLERS:
            result = simulate(maneuver, make_controller(ctl_name, params), params)
            entry[ctl_name] = compute_metrics(result, maneuver).to_dict()
            write_csv(out / f"{name}-{ctl_name}.csv", result.to_columns())
            runs.append(result)
        fig = save(plot_runs(runs, f"{name}: {maneuver.description}"), out / f"{name}.png")
        exp.files.append(fig.name)
        exp.values[name] = entry
    return exp


EXPERIMENTS: dict[str, Callable[[PlantParams, Path, bool], Experiment]] = {
    "suite": suite, **ident_figures.FIGURES, **pedal_figures.FIGURES, **gpc_figures.FIGURES,
    **family_figure.FIGURES}
EXPERIMENTS = dict(sorted(EXPERIMENTS.items(), key=lambda kv: (kv[0] != "suite",
                                                               len(kv[0]), kv[0])))
ALIASES = {**ident_figures.ALIASES, **pedal_figures.ALIASES, **gpc_figures.ALIASES}


def resolve_figures(names: list[str] | None) -> list[str] | None:
    """Experiment keys for ``--figure`` values (19 -> 18, 23 -> 22); None for all."""
    if not names:
        return None
    out: list[str] = []
    for n in names:
        key = ALIASES.get(n, n)
        if key not in EXPERIMENTS:
            known = sorted(set(EXPERIMENTS) | set(ALIASES), key=lambda s: (len(s), s))
            raise ValueError(f"unknown figure {n!r}; available: {', '.join(known)}")
        if key not in out:
            out.append(key)
    return out


def run_suite(out: Path, params: PlantParams, *, quick: bool = False, quiet: bool = False,
              figures: list[str] | None = None, force: bool = False) -> int:
    """Run the experiments into ``out``; 0 when every one ran, 1 otherwise.

    The run is built in a hidden sibling folder that replaces ``out`` as a whole
    at the end (``ehb.runfolder``): an earlier run in ``out`` is never mixed with
    this one, and an interrupted run leaves it as it was. A non-empty ``out``
    that ehb did not build is replaced only with ``force``.
    """
    from ehb.runfolder import run_folder

    with run_folder(out, force=force) as build:
        failed, results = _run_into(build, params, quick, quiet, figures)
    if not quiet:
        _summary(results)
        print(f"\nreport: open {out / 'index.html'} (figures and results.json beside it)")
    if failed:
        print(f"failed experiments: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _run_into(out: Path, params: PlantParams, quick: bool, quiet: bool,
              figures: list[str] | None) -> tuple[list[str], dict[str, Any]]:
    """The experiments, their figures, ``results.json`` and ``index.html`` into ``out``."""
    keys = figures if figures is not None else list(EXPERIMENTS)
    results: dict[str, Any] = {"ehb_version": __version__, "quick": quick,
                               "experiments": {}, "claims": []}
    failed = []
    t_start = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(keys, desc="ehb reproduce", unit="exp", disable=quiet, file=sys.stderr,
               bar_format="{desc}: {n_fmt}/{total_fmt} [{elapsed}] {postfix}")
    for key in bar:
        bar.set_postfix_str(f"figure {key}" if key != "suite" else "maneuver suite")
        t0 = time.perf_counter()
        try:
            exp = EXPERIMENTS[key](params, out, quick)
            entry = exp.to_dict()
            for c in entry["claims"]:
                results["claims"].append({"figure": key, **c})
        except Exception as exc:  # one experiment's failure must not lose the others
            entry = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            failed.append(key)
        entry["wall_time_s"] = time.perf_counter() - t0
        results["experiments"][key] = entry
    bar.close()
    results["wall_time_s"] = time.perf_counter() - t_start
    write_json(out / "results.json", results)
    write_report(out, results)
    return failed, results


def _summary(results: dict[str, Any]) -> None:
    suite_entry = results["experiments"].get("suite", {})
    if "error" not in suite_entry and suite_entry:
        print(f"\n{'maneuver':14s} {'controller':10s} "
              + " ".join(f"{k:>15s}" for k in SUMMARY_KEYS))
        for name, entry in suite_entry["values"].items():
            for ctl in SUITE_CONTROLLERS:
                row = entry[ctl]
                cells = [f"{'-' if row[k] is None else f'{row[k]:.3g}':>15s}" for k in SUMMARY_KEYS]
                print(f"{name:14s} {ctl:10s} " + " ".join(cells))
    claims = results["claims"]
    if claims:
        print(f"\nclaims of the paper on this plant ({sum(c['passed'] for c in claims)}/"
              f"{len(claims)} hold):")
        for c in claims:
            print(f"  [{'pass' if c['passed'] else 'FAIL'}] Fig {c['figure']}: {c['name']}")
        bad = [c for c in claims if not c["passed"]]
        if bad:
            print("claims that failed: " + "; ".join(f"Fig {c['figure']} {c['name']}"
                                                     for c in bad))
    for key, entry in results["experiments"].items():
        if "error" in entry:
            print(f"experiment {key} FAILED: {entry['error']}")
