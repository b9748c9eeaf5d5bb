"""``ehb faults`` (the fault matrix) and the ``--fault`` plant of ``ehb simulate``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from ehb.cli_common import load_params, out_dir
from ehb.faults.matrix import CaseRun, driver_force, fault_matrix
from ehb.faults.plant import FaultyPlant
from ehb.faults.spec import KINDS, Fault, parse_fault
from ehb.io import jsonable, write_json, write_text
from ehb.params import PlantParams
from ehb.plant import SensedPlant
from ehb.sim.maneuvers import Maneuver

MATRIX_MANEUVERS = ("step", "track", "pedal-fast-apply", "pedal-slow-release")


def parse_run_faults(specs: Sequence[str], duration_s: float) -> list[Fault]:
    """``--fault SPEC ...`` of a run of ``duration_s``; a ``ValueError`` names a bad spec
    or a fault that starts at or after the end of the run."""
    faults = [parse_fault(s) for s in specs]
    for f in faults:
        if f.t_s >= duration_s:
            raise ValueError(f"fault {f.spec}: starts at or after the end of the run "
                             f"({duration_s:g} s); give a time inside it")
    return faults


def faulty_plant(specs: Sequence[str], maneuver: Maneuver, params: PlantParams, seed: int,
                 control_dt_s: float) -> FaultyPlant:
    """The plant of ``ehb simulate --fault SPEC ...``: the library plant with those faults.

    A ``ValueError`` names a bad spec. Faults inside the run's time only.
    """
    faults = parse_run_faults(specs, maneuver.duration_s)
    return FaultyPlant(SensedPlant(params, seed), faults, pedal_force_n=driver_force(maneuver),
                       control_period_ticks=round(control_dt_s / params.solver.plant_dt_s))


def table(out: dict[str, Any]) -> str:
    """The matrix as a fixed-width text table."""
    def f(v: Any, fmt: str = "{:.3f}") -> str:
        return "-" if v is None else (fmt.format(v) if isinstance(v, float) else str(v))

    lines = [f"{'fault':26s} {'maneuver':19s} {'detector':16s} {'t_obs':>6s} {'detect':>7s} "
             f"{'safe':>6s} {'fallbk':>6s} {'max_err':>7s} {'p_fb':>6s}"]
    for c in out["cases"]:
        lines.append(f"{c['fault']:26s} {c['maneuver']:19s} {f(c['detector']):16s} "
                     f"{f(c['t_observable_s'], '{:.2f}'):>6s} {f(c['detection_time_s']):>7s} "
                     f"{f(c['safe_time_s']):>6s} {f(c['fallback_time_s']):>6s} "
                     f"{f(c['max_pressure_error_mpa'], '{:.2f}'):>7s} "
                     f"{f(c['fallback_pressure_mpa'], '{:.2f}'):>6s}")
    t = out["targets"]
    lines.append("")
    lines.append(f"false alarms on the nominal runs: {out['false_alarms']}")
    lines.append(f"observable cases detected within {t['detect_within_s'] * 1e3:g} ms: "
                 f"{t['detected_in_time']} of {t['observable_cases']}")
    lines.append(f"late or missed: {', '.join(t['late_or_missed']) or 'none'}")
    if t.get("detected_before_fault"):
        lines.append(f"detected before the fault (false alarms): "
                     f"{', '.join(t['detected_before_fault'])}")
    reasons: dict[str, list[str]] = {}
    for c in out["cases"]:
        if c.get("late_reason"):
            reasons.setdefault(c["late_reason"], []).append(f"{c['kind']} {c['maneuver']}")
    for why, which in reasons.items():
        lines.append(f"  why ({', '.join(which)}): {why}")
    lines.append(f"not in the safe state within {t['safe_within_s'] * 1e3:g} ms of detection: "
                 f"{', '.join(t['not_safe_in_time']) or 'none'}")
    lines.append(f"left below the fallback's pressure by more than "
                 f"{t['below_fallback_tol_mpa']:g} MPa: {', '.join(t['below_fallback']) or 'none'}")
    return "\n".join(lines) + "\n"


def cmd_faults(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    folder = out_dir(args.out)                 # a bad --out fails before the runs
    from ehb.faults.figures import case_figure
    from ehb.plot import save

    def figure(run: CaseRun) -> None:
        assert run.fault is not None
        name = f"{run.result.maneuver}_{run.fault.kind}.png"
        save(case_figure(run), folder / name)

    out = fault_matrix(params, quick=args.quick, kinds=tuple(args.kind) if args.kind else None,
                       maneuvers=tuple(args.maneuver) if args.maneuver else None, on_run=figure)
    write_json(folder / "faults.json", out)
    text = table(out)
    write_text(folder / "faults.txt", text)
    if args.json:
        print(json.dumps(jsonable(out)))
    else:
        print(text, end="")
        print(f"wrote {folder / 'faults.json'}, {folder / 'faults.txt'} and "
              f"{len(out['cases'])} PNGs")
    return 0


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``ehb faults``."""
    p = sub.add_parser("faults", help="run the fault matrix: inject, detect, react, fall back",
                       description="Inject every fault kind into step, track, pedal-fast-apply "
                                   "and pedal-slow-release (gpc-dz behind the fault "
                                   "supervisor), and report detection, safe state and "
                                   "hydraulic fallback per case (docs/faults.md).")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="write faults.json, faults.txt and a PNG per case here")
    p.add_argument("--json", action="store_true",
                   help='print {"cases": [...], "false_alarms": N, ...} as one JSON object')
    p.add_argument("--quick", action="store_true",
                   help="end each run 0.6 s after its fault (for CI)")
    p.add_argument("--kind", action="append", choices=list(KINDS), metavar="KIND",
                   help=f"only this fault kind (repeatable; default all: {', '.join(KINDS)})")
    p.add_argument("--maneuver", action="append", choices=MATRIX_MANEUVERS, metavar="NAME",
                   help=f"only this maneuver (repeatable; default {', '.join(MATRIX_MANEUVERS)})")
    p.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    p.set_defaults(func=cmd_faults)
