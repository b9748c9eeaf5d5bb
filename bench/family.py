"""The family benchmark: ten controllers on held-out variants of the ``wide`` family.

For each evaluation variant (``ehb.plant.family.sample("wide", N, split="eval")``):
the virtual bench, identification of both stages, the design on those models,
and every maneuver of the benchmark with ``gpc-dz (designed)`` (also with
reference prediction, with the coast stop, with both, with both and the
stop's full-power rise, and predicting with the tracking mode), ``pmpc (fitted)``
(physical-model predictive control on the parameters fitted to the same bench
record), ``gpc-dz (shipped)``, ``pid-dz`` and the relay (``ehb.experiments.family``; what is run
and how each metric is defined: docs/family-bench.md). Prints issue 13's target
table, the table by maneuver group (p50/p95/max over variants), how many
variants cannot physically follow each ramp, and the wall time, date and machine.

``--split design`` runs the same chain on the ``design`` split instead: the
variants to choose settings on, so that the held-out ones judge only.

Usage: ``python bench/family.py [--variants N] [--split eval|design]
[--workers W | --scheduler ADDRESS] [--json FILE] [--per-maneuver] [--markdown]``
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

from ehb.experiments.family import (
    FAMILY,
    SPLIT,
    VariantRun,
    aggregate,
    cannot_follow_counts,
    run_family,
)
from ehb.experiments.family_table import (
    format_table,
    format_targets,
    targets_markdown,
    to_json,
)
from ehb.io import write_text


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number; give one >= 1") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n} must be >= 1")
    return n


def _check_json_path(ap: argparse.ArgumentParser, path: str | None) -> None:
    """A --json that cannot be written fails now, before the runs, not after them."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        ap.error(f"--json {path}: is a folder; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        ap.error(f"--json {path}: folder {parent} does not exist or cannot be written; "
                 "give a file in a folder you may write to")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=_positive, default=50,
                    help="variants of the wide family (default: %(default)s)")
    ap.add_argument("--split", choices=("eval", "design"), default=SPLIT,
                    help="eval: the held-out variants the benchmark judges on (default); "
                         "design: the variants to tune on, so that a setting is chosen "
                         "without looking at the held-out ones")
    ap.add_argument("--workers", type=_positive, default=os.cpu_count() or 1,
                    help="worker processes of a local dask cluster, one variant per task "
                         "(default: the CPU count)")
    ap.add_argument("--scheduler", metavar="ADDRESS",
                    help="run on this dask.distributed scheduler (tcp://HOST:8786) instead")
    ap.add_argument("--json", metavar="FILE", help="write every number to FILE as JSON")
    ap.add_argument("--per-maneuver", action="store_true",
                    help="one row per maneuver instead of per maneuver group")
    ap.add_argument("--markdown", action="store_true",
                    help="also print the target table as Markdown (for the README)")
    a = ap.parse_args()
    _check_json_path(ap, a.json)

    started = datetime.datetime.now(datetime.UTC)
    t0 = time.perf_counter()
    done = 0

    def progress(r: VariantRun) -> None:
        nonlocal done
        done += 1
        print(f"\rvariant {r.index:3d} done ({done}/{a.variants}, "
              f"{time.perf_counter() - t0:.0f} s)", end="", file=sys.stderr, flush=True)

    runs = run_family(a.variants, workers=a.workers, progress=progress, scheduler=a.scheduler,
                      split=a.split)
    wall_s = time.perf_counter() - t0
    print(file=sys.stderr)
    table = aggregate(runs)
    counts = cannot_follow_counts(runs)
    errors = {f"variant {r.index}: {k}": v for r in runs for k, v in r.errors.items()}
    meta = {
        "date_utc": started.strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.platform()}, {platform.processor() or platform.machine()}",
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "family": FAMILY, "split": a.split, "variants": a.variants, "workers": a.workers,
        "wall_time_s": round(wall_s, 1),
        "errors": errors,
    }

    print(f"family benchmark: {a.variants} variants of {FAMILY!r} ({a.split!r} split"
          + ("" if a.split == SPLIT else ": for tuning, not the held-out judgement")
          + f"), {a.workers} worker(s)")
    print(f"{meta['date_utc']}; {meta['machine']}; {meta['cpu_count']} CPUs; "
          f"Python {meta['python']}")
    print()
    print(format_targets(table))
    print()
    if a.markdown:
        print(targets_markdown(table))
        print()
    print(format_table(table, per_maneuver=a.per_maneuver))
    print()
    print("variants that cannot follow a ramp (full-PWM slope over 1-9 MPa below its rate; "
          "left out of its row): "
          + ", ".join(f"{k} MPa/s: {n}/{a.variants}" for k, n in counts.items()))
    if errors:
        print(f"{len(errors)} failed part(s) (their numbers are missing):")
        for k, v in list(errors.items())[:20]:
            print(f"  {k}: {v}")
    print(f"wall time {wall_s:.1f} s for {a.variants} variants on {a.workers} worker(s)")
    if a.json:
        try:
            write_text(a.json, json.dumps(to_json(runs, table, counts, meta), indent=1) + "\n")
        except OSError as exc:
            print(f"error: --json {a.json}: cannot write it ({exc.strerror or exc}); the "
                  "tables above are complete", file=sys.stderr)
            return 2
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
