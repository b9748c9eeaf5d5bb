"""``ehb sweep``: many plants, maneuvers and controllers, locally or on a dask cluster.

    ehb sweep --param NAME=DIST ... --samples N --maneuver M ... --controller C ...
              --out DIR [--spec FILE] [--seed N] [--design lhs|sobol] [--duration S]
              [--params FILE] [--models FILE [--controller-file FILE]]
              [--workers N | --scheduler ADDRESS] [--json] [--quiet]

Writes ``DIR/parts/*.parquet`` (one row per run), ``DIR/spec.json``,
``DIR/summary.json``, the plots and ``DIR/index.html``. Started again with the
same spec it finishes what is missing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ehb.cli_common import UsageError, number, positive_float
from ehb.io import jsonable, write_json
from ehb.sweep import CHUNK_PLANT_S, DEFAULT_DESIGN, DEFAULT_SEED, PART_MAX_AGE_S, PART_RUNS


def _add_sweep(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    sw = sub.add_parser(
        "sweep", help="many plant variants x maneuvers x controllers, into Parquet",
        description="Sample plant parameters by a seeded quasi-random design, run every "
                    "set through every maneuver with every controller (locally on all "
                    "cores, or on a dask.distributed cluster), stream one Parquet row per "
                    "run into DIR and summarise. Resumable: the same command finishes a "
                    "killed sweep.",
        epilog="distributions: uniform:LO:HI, normal:MEAN:SD (clipped to the parameter's "
               "valid range), choice:A,B,... (one per sample), list:A,B,... (every sample "
               "with each value). Names as `ehb params` lists them; gpc.Np, gpc.Nu and "
               "gpc.gamma sweep the motor GPC's settings.")
    sw.add_argument("--param", action="append", default=[], metavar="NAME=DIST",
                    help="a swept parameter, e.g. wheel.bulk_modulus_pa=uniform:1e8:2e8")
    sw.add_argument("--samples", type=number(int, 1, 10_000_000, "--samples"), metavar="N",
                    help="parameter sets drawn by the design")
    sw.add_argument("--maneuver", action="append", default=[], metavar="NAME",
                    help="a maneuver of `ehb simulate --list` (repeat for more)")
    sw.add_argument("--controller", action="append", default=[], metavar="NAME",
                    help="a controller of `ehb simulate --list` (repeat for more)")
    sw.add_argument("--seed", type=number(int, 0, 2**31 - 1, "--seed"),
                    help="design seed; sample i has sensor-noise seed SEED + i "
                         f"(default {DEFAULT_SEED})")
    sw.add_argument("--design", choices=["lhs", "sobol"],
                    help="quasi-random design: lhs (Latin hypercube) or sobol (scrambled "
                         f"Sobol) (default {DEFAULT_DESIGN})")
    sw.add_argument("--duration", type=positive_float, metavar="S",
                    help="length of every run (default: each maneuver's own)")
    sw.add_argument("--params", metavar="FILE",
                    help="the parameter set the sampled values replace values of (TOML)")
    sw.add_argument("--models", metavar="FILE.toml",
                    help="the GPC of every set on this model file's models (ehb identify "
                         "--out FILE.toml), not on each set's own identification")
    sw.add_argument("--controller-file", metavar="FILE.toml",
                    help="with --models: the GPC's settings from this controller file (ehb "
                         "design MODEL.toml --out FILE.toml)")
    sw.add_argument("--spec", metavar="FILE", help="the spec as a TOML file (flags override)")
    sw.add_argument("--out", required=True, metavar="DIR", help="results folder")
    sw.add_argument("--workers", type=number(int, 1, 4096, "--workers"), metavar="N",
                    help="local worker processes (default: one per core)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="run on this dask.distributed scheduler (tcp://HOST:8786)")
    sw.add_argument("--chunk-runs", type=number(int, 1, 1_000_000, "--chunk-runs"),
                    metavar="N",
                    help=f"runs per task (default: about {CHUNK_PLANT_S:g} simulated s)")
    sw.add_argument("--part-runs", type=number(int, 1, 1_000_000, "--part-runs"),
                    default=PART_RUNS, metavar="N",
                    help="runs per Parquet part file (default %(default)s; a part is also "
                         f"written every {PART_MAX_AGE_S:g} s)")
    sw.add_argument("--no-report", action="store_true",
                    help="skip the plots and index.html (summary.json is still written)")
    sw.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=cmd_sweep)


def _print_summary(summary: dict[str, object], out: Path) -> None:
    s = summary
    print(f"{s['runs']} runs ({s['ok']} ok, {s['failed']} failed, {s['invalid']} invalid "
          f"parameter sets), {s['computed_runs']} this time, in {s['wall_time_s']:.1f} s "
          f"({s['run_wall_time_s']:.1f} s running on {s['workers']} workers: "
          f"{s['run_plant_seconds_per_s'] or 0:.0f} plant-s per s)")
    print(f"{'controller':10s} {'maneuver':20s} {'metric':16s} {'p5':>10s} {'p50':>10s} "
          f"{'p95':>10s} {'max':>10s}")
    metrics = s["metrics"]
    assert isinstance(metrics, dict)
    for c, by_m in metrics.items():
        for m, by_k in by_m.items():
            for k, sp in by_k.items():
                cells = ["-" if sp[q] is None else f"{sp[q]:.4g}"
                         for q in ("p5", "p50", "p95", "max")]
                print(f"{c:10s} {m:20s} {k:16s} " + " ".join(f"{x:>10s}" for x in cells))
    print(f"wrote {out}")


def _dropped_files(args: argparse.Namespace) -> list[str]:
    """A note for each file of the spec file that the command line's files replace."""
    from ehb.sweep.specfile import SpecArgs, unused_spec_files

    return unused_spec_files(SpecArgs(models=args.models, controller_file=args.controller_file),
                             args.spec)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ehb.sweep.execute import SweepIncomplete, execute
    from ehb.sweep.specfile import SpecArgs, build_spec
    from ehb.sweep.summary import summarize

    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers is for a local sweep; a --scheduler's cluster has its own "
                         "workers")
    try:
        spec = build_spec(SpecArgs(tuple(args.param), args.samples, tuple(args.maneuver),
                                   tuple(args.controller), args.seed, args.design,
                                   args.duration, args.params, args.models,
                                   args.controller_file), args.spec)
        _, notes = spec.sample_values()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    notes = [*notes, *_dropped_files(args)]
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder (new, or a sweep's to resume)")
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    try:
        outcome = execute(spec, out, workers=args.workers, scheduler=args.scheduler,
                          chunk_runs=args.chunk_runs, part_runs=args.part_runs,
                          progress=not args.quiet)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except SweepIncomplete as exc:
        print(f"ehb: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if args.scheduler is None:
            raise
        raise UsageError(f"cannot reach the dask scheduler at {args.scheduler} ({exc}); "
                         "check --scheduler (tcp://HOST:PORT)") from None
    summary = summarize(spec, out, outcome, notes)
    write_json(out / "summary.json", summary)
    if not args.no_report:
        from ehb.sweep.report import write_sweep_report

        write_sweep_report(out, spec, summary)
    if args.json:
        print(json.dumps(jsonable(summary)))
    else:
        _print_summary(summary, out)
    return 0
