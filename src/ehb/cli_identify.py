"""``ehb identify``: identification from a data file, or the virtual test bench."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ehb.cli_common import UsageError, load_params, out_dir
from ehb.io import jsonable, write_json

if TYPE_CHECKING:
    from ehb.ident.data import Dataset
    from ehb.ident.identify import StageResult
    from ehb.ident.modelfile import Provenance


def cmd_identify(args: argparse.Namespace) -> int:
    from ehb.ident.data import DataError, parse_map, read_dataset
    from ehb.ident.identify import (
        PRESSURIZE_NA,
        PRESSURIZE_NB,
        identify_depressurize,
        identify_pressurize,
    )
    from ehb.ident.report import describe

    if args.physical is not None:
        return _identify_physical(args)
    if args.bench:
        if args.data is not None:
            raise UsageError("give either DATA or --bench, not both")
        return _identify_bench(args)
    if args.data is None:
        raise UsageError("give a data file (CSV, MF4 or MAT) or --bench")
    if args.params is not None or args.seed != 0 or args.coast_runs:
        flag = ("--params" if args.params is not None else "--seed" if args.seed != 0
                else "--coast-runs")
        raise UsageError(f"{flag} applies to --bench only (the plant, noise and plan of the "
                         "virtual bench); a data file brings its own: drop the flag")
    model_out = _model_path(args.out)
    if args.out is not None and model_out is None:
        raise UsageError(f"--out {args.out}: with a data file, --out names the model file to "
                         "write; give it the suffix .toml")
    if args.stage is None and model_out is None:
        raise UsageError("--stage pressurize|depressurize is required with a data file (or "
                         "--out FILE.toml to identify both stages into a model file)")
    if args.stage is None:
        return _identify_both(args, model_out)
    try:
        ds = read_dataset(args.data, parse_map(args.map), progress=not args.json)
        if args.stage == "pressurize":
            res = identify_pressurize(ds, na=args.na, nb=args.nb, delay=args.delay,
                                      linear_input=args.linear_input, method=args.method,
                                      output_map=args.output_map, tail_s=args.tail)
        else:
            if args.na != PRESSURIZE_NA or args.nb != PRESSURIZE_NB:
                raise UsageError("--na/--nb apply to the pressurising model; the release "
                                 "model of eq 18 has fixed orders")
            if args.tail is not None:
                raise UsageError("--tail applies to the pressurising records; the release "
                                 "records start after the motor has stopped")
            res = identify_depressurize(ds, delay=args.delay, linear_input=args.linear_input,
                                        method=args.method)
    except DataError as exc:
        raise UsageError(str(exc)) from None
    if model_out is not None:
        _write_model_file(model_out, [res], _record_provenance(args.data, ds), args.json)
    if args.json:
        print(json.dumps(jsonable(res.to_dict())))
    else:
        print(describe(res))
    return 0


def _identify_bench(args: argparse.Namespace) -> int:
    from ehb.ident.bench import COAST_RUNS, BenchSettings, run_bench
    from ehb.ident.data import write_csv_dataset, write_mf4_dataset
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.modelfile import (
        dataset_sha256,
        model_file_from_results,
        provenance_of,
        write_models,
    )
    from ehb.ident.report import describe, plot_fit

    params = load_params(args.params)
    model_out = _model_path(args.out)        # checked before the bench runs
    if args.out is not None and model_out is None:
        out_dir(args.out)                    # a folder: a bad one fails now, not after the run
    plan = COAST_RUNS if args.coast_runs else {}
    ds = run_bench(params, BenchSettings(seed=args.seed, **plan))
    press = identify_pressurize(ds, method=args.method, output_map=args.output_map,
                                tail_s=args.tail)
    rel = identify_depressurize(ds, method=args.method)
    result = {"pressurize": press.to_dict(), "depressurize": rel.to_dict()}
    if model_out is not None:                # a model file only: the record stays in memory
        prov = provenance_of(None, 1.0 / ds.dt_s, source=f"virtual bench (seed {args.seed}"
                             f"{', coast runs' if args.coast_runs else ''})",
                             sha256=dataset_sha256(ds))
        _write_model_file(model_out, [press, rel], prov, args.json)
    elif args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        written = [write_csv_dataset(out / "bench.csv", ds),
                   write_mf4_dataset(out / "bench.mf4", ds),
                   plot_fit(press, out / "fig8-pressurize-fit.png"),
                   plot_fit(rel, out / "depressurize-fit.png"),
                   write_json(out / "identified.json", result)]
        # the models as a model file, traced to the MF4 record written beside it
        written.append(write_models(out / "model.toml", model_file_from_results(
            [press, rel], provenance_of(out / "bench.mf4", 1.0 / ds.dt_s))))
        if not args.json:
            for p in written:
                print(f"wrote {p}")
    if args.json:
        print(json.dumps(jsonable(result)))
    else:
        print(describe(press))
        print(describe(rel))
    return 0


def _model_path(out: str | None) -> Path | None:
    """``--out`` as a model file (suffix ``.toml``), else ``None`` (a folder, or none).

    Checked before anything is computed: a path that cannot be written fails at once.
    """
    if out is None or Path(out).suffix.lower() != ".toml":
        return None
    from ehb.io import OutputError, check_writable_file

    try:
        return check_writable_file(Path(out), "--out")
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def _record_provenance(path: str, ds: Dataset) -> Provenance:
    from ehb.ident.modelfile import provenance_of

    return provenance_of(path, 1.0 / ds.dt_s)


def _write_model_file(path: Path, results: list[StageResult], prov: Provenance,
                      quiet: bool) -> None:
    from ehb.ident.modelfile import model_file_from_results, write_models

    write_models(path, model_file_from_results(results, prov))
    if not quiet:
        print(f"wrote {path}")


def _identify_both(args: argparse.Namespace, model_out: Path | None) -> int:
    """Both stages from one record into a model file: those the record holds."""
    from ehb.ident.data import DataError, parse_map, read_dataset
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.report import describe

    if args.delay is not None:
        raise UsageError("--delay N applies to one stage: give --stage with it (the two "
                         "stages have different delays), or leave it at auto")
    try:
        ds = read_dataset(args.data, parse_map(args.map))
    except DataError as exc:
        raise UsageError(str(exc)) from None
    found: list[StageResult] = []
    missing: list[str] = []
    try:
        found.append(identify_pressurize(ds, na=args.na, nb=args.nb,
                                         linear_input=args.linear_input, method=args.method,
                                         output_map=args.output_map, tail_s=args.tail))
    except DataError as exc:
        missing.append(f"pressurize: {exc}")
    try:
        found.append(identify_depressurize(ds, linear_input=args.linear_input,
                                           method=args.method))
    except DataError as exc:
        missing.append(f"depressurize: {exc}")
    if not found:
        raise UsageError("no stage could be identified: " + "; ".join(missing))
    for text in missing:
        print(f"ehb: note: stage left out of the model file, {text}", file=sys.stderr)
    if model_out is not None:
        _write_model_file(model_out, found, _record_provenance(args.data, ds), args.json)
    if args.json:
        print(json.dumps(jsonable({r.stage: r.to_dict() for r in found})))
    else:
        for r in found:
            print(describe(r))
    return 0


def _identify_physical(args: argparse.Namespace) -> int:
    """``--physical FILE.toml``: the physical fit of a record (or of the virtual bench's)."""
    from ehb.ident.bench import COAST_RUNS, BenchSettings, run_bench
    from ehb.ident.data import DataError, parse_map, read_dataset
    from ehb.ident.identify import DEFAULT_METHOD, PRESSURIZE_NA, PRESSURIZE_NB
    from ehb.ident.physical import fit_physical
    from ehb.io import OutputError, check_writable_file, write_text

    out = Path(args.physical)
    if out.suffix.lower() != ".toml":
        raise UsageError(f"--physical {args.physical}: name the parameter file to write, with "
                         "the suffix .toml")
    for flag, given in (("--stage", args.stage is not None), ("--out", args.out is not None),
                        ("--delay", args.delay is not None), ("--tail", args.tail is not None),
                        ("--na", args.na != PRESSURIZE_NA), ("--nb", args.nb != PRESSURIZE_NB),
                        ("--method", args.method != DEFAULT_METHOD),
                        ("--no-output-map", not args.output_map)):
        if given:
            raise UsageError(f"{flag} applies to the ARX identification, not to --physical "
                             "(the physical fit takes the whole record): drop the flag")
    if args.linear_input:
        raise UsageError("--linear-input says the record's command columns are linearised "
                         "inputs; the physical fit replays PWM duties: give a record of the "
                         "PWM duties, without --linear-input")
    try:
        check_writable_file(out, "--physical")
    except OutputError as exc:
        raise UsageError(str(exc)) from None
    base = load_params(args.params)
    if args.bench:
        if args.data is not None:
            raise UsageError("give either DATA or --bench, not both")
        plan = COAST_RUNS if args.coast_runs else {}
        ds = run_bench(base, BenchSettings(seed=args.seed, **plan))
        source = f"the virtual bench (seed {args.seed})"
    elif args.data is None:
        raise UsageError("give a data file (CSV, MF4 or MAT) or --bench")
    else:
        if args.seed != 0 or args.coast_runs:
            raise UsageError("--seed/--coast-runs apply to --bench only: a data file brings "
                             "its own noise and plan")
        try:
            ds = read_dataset(args.data, parse_map(args.map), progress=not args.json)
        except DataError as exc:
            raise UsageError(str(exc)) from None
        source = str(args.data)
    try:
        fit = fit_physical(ds, base)
    except ValueError as exc:
        raise UsageError(f"{source}: {exc}") from None
    law = "soft at low pressure" if fit.values["pv_nonlinear"] else "linear"
    head = [f"# ehb identify --physical: the physical parameters fitted to {source}",
            f"# replay RMS {fit.rms_mpa:.4f} MPa against the record; P-V law: {law}"]
    head += [f"#   {k} = {v!r}" for k, v in fit.values.items()]
    write_text(out, "\n".join(head) + "\n" + fit.params.to_toml())
    summary = {"file": str(out), "rms_mpa": fit.rms_mpa, "values": fit.values,
               "rms_by_law": {("soft" if k else "linear"): v for k, v in fit.rms_by_law.items()}}
    if args.json:
        print(json.dumps(jsonable(summary)))
    else:
        print(f"physical fit of {source}: replay RMS {fit.rms_mpa:.4f} MPa, P-V law {law}")
        for k, v in fit.values.items():
            print(f"  {k:24s} {v:.6g}")
        print(f"wrote {out}")
    return 0
