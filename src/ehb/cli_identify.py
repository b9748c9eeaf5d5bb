"""``ehb identify``: identification from a data file, or the virtual test bench."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ehb.cli_common import UsageError, load_params
from ehb.io import jsonable, write_json


def cmd_identify(args: argparse.Namespace) -> int:
    from ehb.ident.data import DataError, parse_map, read_dataset
    from ehb.ident.identify import (
        PRESSURIZE_NA,
        PRESSURIZE_NB,
        identify_depressurize,
        identify_pressurize,
    )
    from ehb.ident.report import describe

    if args.bench:
        if args.data is not None:
            raise UsageError("give either DATA or --bench, not both")
        return _identify_bench(args)
    if args.data is None:
        raise UsageError("give a data file (CSV, MF4 or MAT) or --bench")
    if args.stage is None:
        raise UsageError("--stage pressurize|depressurize is required with a data file")
    try:
        ds = read_dataset(args.data, parse_map(args.map))
        if args.stage == "pressurize":
            res = identify_pressurize(ds, na=args.na, nb=args.nb, delay=args.delay,
                                      linear_input=args.linear_input, method=args.method)
        else:
            if args.na != PRESSURIZE_NA or args.nb != PRESSURIZE_NB:
                raise UsageError("--na/--nb apply to the pressurising model; the release "
                                 "model of eq 18 has fixed orders")
            res = identify_depressurize(ds, delay=args.delay, linear_input=args.linear_input,
                                        method=args.method)
    except DataError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(jsonable(res.to_dict())))
    else:
        print(describe(res))
    return 0


def _identify_bench(args: argparse.Namespace) -> int:
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.data import write_csv_dataset, write_mf4_dataset
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.report import describe, plot_fit

    params = load_params(args.params)
    ds = run_bench(params, BenchSettings(seed=args.seed))
    press = identify_pressurize(ds, method=args.method)
    rel = identify_depressurize(ds, method=args.method)
    result = {"pressurize": press.to_dict(), "depressurize": rel.to_dict()}
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        written = [write_csv_dataset(out / "bench.csv", ds),
                   write_mf4_dataset(out / "bench.mf4", ds),
                   plot_fit(press, out / "fig8-pressurize-fit.png"),
                   plot_fit(rel, out / "depressurize-fit.png"),
                   write_json(out / "identified.json", result)]
        if not args.json:
            for p in written:
                print(f"wrote {p}")
    if args.json:
        print(json.dumps(jsonable(result)))
    else:
        print(describe(press))
        print(describe(rel))
    return 0
