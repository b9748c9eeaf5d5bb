"""The ``ehb`` command line.

    ehb simulate --maneuver NAME --controller NAME [--dead-zone] [--params FILE]
                 [--target MPA] [--duration S] [--seed N] [--out DIR] [--json]
    ehb simulate --list
    ehb reproduce [--out DIR] [--quick] [--quiet]
    ehb params [--write FILE]

Bad names and values exit with status 2 and a message saying what is allowed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from ehb.io import jsonable, write_csv, write_json
from ehb.params import PlantParams
from ehb.sim.controllers import CONTROLLERS, make_controller
from ehb.sim.loop import SimResult, simulate
from ehb.sim.maneuvers import MANEUVERS, Maneuver, make_maneuver
from ehb.sim.metrics import compute_metrics


class UsageError(Exception):
    """Bad input from the user: reported with exit status 2."""


def _load_params(path: str | None) -> PlantParams:
    if path is None:
        return PlantParams()
    try:
        return PlantParams.from_toml(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0.0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def run_one(maneuver: Maneuver, controller_name: str, params: PlantParams,
            seed: int = 0, dead_zone: bool = False) -> tuple[SimResult, dict[str, object]]:
    """Simulate one controller through one maneuver; the result and its metrics."""
    controller = make_controller(controller_name, params, dead_zone=dead_zone)
    result = simulate(maneuver, controller, params, seed=seed)
    metrics = compute_metrics(result, maneuver).to_dict()
    return result, metrics


def write_run(out: Path, result: SimResult, metrics: dict[str, object]) -> list[Path]:
    """CSV time series, PNG plot and metrics.json of one run into ``out``."""
    from ehb.plot import plot_runs, save

    out.mkdir(parents=True, exist_ok=True)
    return [
        write_csv(out / "timeseries.csv", result.to_columns()),
        save(plot_runs([result]), out / "plot.png"),
        write_json(out / "metrics.json", {"maneuver": result.maneuver,
                                          "controller": result.controller, **metrics}),
    ]


def cmd_simulate(args: argparse.Namespace) -> int:
    if args.list:
        print("maneuvers:")
        for name, build in MANEUVERS.items():
            print(f"  {name:14s} {build().description}")
        print("controllers:")
        for name in CONTROLLERS:
            print(f"  {name}")
        return 0
    params = _load_params(args.params)
    try:
        maneuver = make_maneuver(args.maneuver, args.duration, args.target)
        result, metrics = run_one(maneuver, args.controller, params, args.seed, args.dead_zone)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.out is not None:
        written = write_run(Path(args.out), result, metrics)
        if not args.json:
            for p in written:
                print(f"wrote {p}")
    if args.json:
        print(json.dumps(jsonable(metrics)))
    else:
        _print_metrics(result.maneuver, result.controller, metrics)
    return 0


def _print_metrics(maneuver: str, controller: str, metrics: dict[str, object]) -> None:
    print(f"{maneuver} / {controller}")
    for key, value in metrics.items():
        shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
        print(f"  {key:20s} {shown}")


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ehb.reproduce import run_suite

    params = _load_params(args.params)
    return run_suite(Path(args.out), params, quick=args.quick, quiet=args.quiet)


def cmd_params(args: argparse.Namespace) -> int:
    params = _load_params(args.params)
    if args.write:
        path = Path(args.write)
        if path.exists() and not args.force:
            raise UsageError(f"{path} exists; pass --force to overwrite it")
        path.write_text(params.to_toml(), encoding="utf-8")
        print(f"wrote {path}")
        return 0
    for name, value, unit, why in params.table():
        print(f"{name:42s} {value:<12.6g} {unit:14s} {why}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ehb", description="Electro-hydraulic brake pressure control (Xiong et al. 2018).")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="run one controller through one maneuver",
                         description="Run one controller through one maneuver on the "
                                     "simulated plant and report its metrics.")
    sim.add_argument("--maneuver", default="step", choices=list(MANEUVERS),
                     help="reference profile (default: step)")
    sim.add_argument("--controller", default="pid", choices=list(CONTROLLERS),
                     help="controller (default: pid)")
    sim.add_argument("--dead-zone", action="store_true",
                     help="put the controller behind the eq-40 error dead zone (pid -> pid-dz)")
    sim.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    sim.add_argument("--target", type=_positive_float, metavar="MPA",
                     help="step target pressure in MPa (step only; default 8)")
    sim.add_argument("--duration", type=_positive_float, metavar="S",
                     help="length of the run in seconds (default: the maneuver's)")
    sim.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    sim.add_argument("--out", metavar="DIR",
                     help="write timeseries.csv, plot.png and metrics.json into DIR")
    sim.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    sim.add_argument("--list", action="store_true", help="list maneuvers and controllers")
    sim.set_defaults(func=cmd_simulate)

    rep = sub.add_parser("reproduce", help="run the built-in experiment suite",
                         description="Run every built-in experiment and write figures, "
                                     "results.json and a summary into DIR.")
    rep.add_argument("--out", default="results", metavar="DIR",
                     help="output folder (default: results)")
    rep.add_argument("--quick", action="store_true", help="shorter runs, for CI")
    rep.add_argument("--quiet", action="store_true", help="no progress output")
    rep.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    rep.set_defaults(func=cmd_reproduce)

    par = sub.add_parser("params", help="show or write the plant parameter set")
    par.add_argument("--params", metavar="FILE", help="start from this TOML file")
    par.add_argument("--write", metavar="FILE", help="write the set as a commented TOML file")
    par.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    par.set_defaults(func=cmd_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"ehb: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
