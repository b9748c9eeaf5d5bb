"""The ``ehb`` command line.

    ehb simulate --maneuver NAME --controller NAME [--dead-zone] [--params FILE]
                 [--target MPA] [--duration S] [--seed N] [--out DIR] [--json]
    ehb simulate --reference FILE.csv | --models FILE.toml ... (see --help)
    ehb simulate --list
    ehb reproduce [--out DIR] [--quick] [--quiet] [--figure N ...]
    ehb params [--write FILE] [--family NAME --sample K --split eval|design]
    ehb identify DATA --stage pressurize|depressurize [--na N --nb N --delay auto|N]
                 [--linear-input] [--no-output-map] [--tail auto|S] [--map NAME=CHANNEL ...]
                 [--method ls|rls] [--json]
    ehb identify DATA --out FILE.toml [--stage ...]   (both stages into a model file)
    ehb identify --bench [--out DIR|FILE.toml] [--json] [--params FILE] [--seed N]
                 [--coast-runs]
    ehb rcp plant|controller --interface I --channel C ...; ehb rcp run ...
    ehb sweep --param NAME=DIST ... --samples N --maneuver M ... --controller C ... --out DIR

Bad names and values exit with status 2 and a message saying what is allowed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ehb.cli_common import (
    RCP_PLANT_RUN_S,
    UsageError,
    add_coast_stop_arg,
    add_model_args,
    delay_arg,
    load_params,
    order_arg,
    positive_float,
    ranges,
    seed_arg,
    tail_arg,
)
from ehb.cli_simulate import (  # noqa: F401 - run_one, write_run: public here too
    MAN_CHOICES,
    _add_simulate,
    cmd_simulate,
    run_one,
    write_run,
)
from ehb.experiments import gpc_figures, ident_figures, pedal_figures
from ehb.ident import PAPER_EQ17
from ehb.ident.identify import (
    DEFAULT_METHOD,
    DEPRESSURIZE_TS_S,
    METHODS,
    PRESSURIZE_NA,
    PRESSURIZE_NB,
    PRESSURIZE_TS_S,
)
from ehb.io import OutputError, check_writable_file, write_text
from ehb.params import PlantParams
from ehb.plant.family import FAMILIES, SPLITS
from ehb.sim.controllers import CONTROLLERS
from ehb.sim.model_file import DEFAULT_MODEL_CONTROLLER


def cmd_identify(args: argparse.Namespace) -> int:
    from ehb.cli_identify import cmd_identify as run

    return run(args)


def cmd_rcp(args: argparse.Namespace) -> int:
    from ehb.cli_rcp import cmd_rcp as run

    return run(args)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ehb.reproduce import resolve_figures, run_suite

    params = load_params(args.params)
    try:
        figures = resolve_figures(args.figure)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:                    # OutputError: --out refused before anything runs
        return run_suite(Path(args.out), params, quick=args.quick, quiet=args.quiet,
                         figures=figures, force=args.force)
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def cmd_params(args: argparse.Namespace) -> int:
    header = ""
    if args.family is not None:
        if args.params is not None:
            raise UsageError("give either --params or --family, not both")
        from ehb.plant.family import variant

        try:
            v = variant(args.family, args.sample, split=args.split)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        params, header = v.params, v.header()
    elif args.sample != 0 or args.split != "eval":
        raise UsageError("--sample and --split pick a variant of a --family NAME")
    else:
        params = load_params(args.params)
    if args.write:
        path = Path(args.write)
        if path.exists() and not args.force:
            raise UsageError(f"{path} exists; pass --force to overwrite it")
        try:
            check_writable_file(path, "--write")
        except OutputError as exc:
            raise UsageError(str(exc)) from None
        write_text(path, header + params.to_toml())
        print(f"wrote {path}")
        return 0
    for name, value, unit, why in params.table():
        print(f"{name:42s} {value:<12.6g} {unit:14s} {why}")
    return 0


#: the plant tick of the default parameter set (``ehb rcp plant`` paces it in real time)
PLANT_DT_S = PlantParams().solver.plant_dt_s
#: the figure numbers ``ehb reproduce --figure`` takes (as ``ehb.reproduce`` gathers them)
FIGURE_NUMBERS = [int(k) for m in (ident_figures, pedal_figures, gpc_figures)
                  for k in (*m.FIGURES, *m.ALIASES)]


def _identify_epilog() -> str:
    """The conventions and data format under ``ehb identify --help``."""
    ts_p, ts_d = f"{PRESSURIZE_TS_S * 1e3:g}", f"{DEPRESSURIZE_TS_S * 1e3:g}"
    nb, tick = PAPER_EQ17.nb, f"{PLANT_DT_S * 1e3:g}"
    return f"""conventions:
  pressurize:   A(z^-1) y(k) = B(z^-1) u(k-1-d)   at {ts_p} ms, u = f_m(motor_pwm)
  depressurize: (1 - z^-1) ln y(k) = b uv(k-1-d)  at {ts_d} ms, uv = f_v(valve_pwm)
  d (--delay, "delay_samples" in JSON) is the dead time beyond the one sample of
  u(k-1). --nb counts B's coefficients after the delay: the paper's nb = d + {nb}
  counts the d leading zeros as well, so the paper's model is --nb {nb} here.

data: CSV with a header t,motor_pwm,valve_pwm,pressure (t in s, PWM duty in
  [0, 1], pressure in MPa), ASAM MDF4 (.mf4) or MATLAB .mat (v5 or v7.3; plain
  variables or a ControlDesk recording struct); --map pressure=CHANNEL names a
  recorded channel. Uniform sampling at {ts_p} ms or a divisor of it ({tick} ms, ...)."""


def _add_reproduce(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rep = sub.add_parser("reproduce", help="run the built-in experiment suite",
                         description="Run every built-in experiment and write figures, "
                                     "results.json and a summary into DIR.")
    rep.add_argument("--out", default="results", metavar="DIR",
                     help="output folder (default: %(default)s)")
    rep.add_argument("--quick", action="store_true", help="shorter runs, for CI")
    rep.add_argument("--quiet", action="store_true", help="no progress output")
    rep.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    rep.add_argument("--figure", nargs="+", metavar="N",
                     help=f"only these figures of the paper ({ranges(FIGURE_NUMBERS)}) or "
                          "'suite'")
    rep.add_argument("--force", action="store_true",
                     help="replace DIR even if it holds files that are not an ehb run "
                          "(an earlier run is always replaced as a whole)")
    rep.set_defaults(func=cmd_reproduce)


def _add_params(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    par = sub.add_parser("params", help="show or write the plant parameter set")
    par.add_argument("--params", metavar="FILE", help="start from this TOML file")
    par.add_argument("--write", metavar="FILE", help="write the set as a commented TOML file")
    par.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    par.add_argument("--family", choices=list(FAMILIES),
                     help="a variant of a family of plants (ehb.plant.family) instead: "
                          "nominal is the default plant, wide spans real units' spread")
    par.add_argument("--sample", type=int, default=0, metavar="K",
                     help="with --family: the variant's index, counted from zero (the "
                          "first variant unless given)")
    par.add_argument("--split", choices=list(SPLITS), default="eval",
                     help="with --family: the seeds to draw from, eval (to judge a "
                          "controller) or design (to tune one) (default: %(default)s)")
    par.set_defaults(func=cmd_params)


def _add_identify(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    idf = sub.add_parser(
        "identify", help="identify the pressurising or release model from data",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Identify a Hammerstein-ARX model of one stage from a bench record, "
                    "or run the virtual test bench (--bench) and identify both.",
        epilog=_identify_epilog())
    idf.add_argument("data", nargs="?", help="CSV, MF4 or MAT record")
    idf.add_argument("--stage", choices=["pressurize", "depressurize"])
    idf.add_argument("--na", type=order_arg, default=PRESSURIZE_NA,
                     help="A's order (default %(default)s)")
    idf.add_argument("--nb", type=order_arg, default=PRESSURIZE_NB,
                     help="B's coefficients after the delay (default %(default)s)")
    idf.add_argument("--delay", type=delay_arg, default=None, metavar="auto|N",
                     help="delay d in samples, or auto (default): least prediction error")
    idf.add_argument("--linear-input", action="store_true",
                     help="the PWM columns are already linearised inputs u (no map)")
    idf.add_argument("--no-output-map", dest="output_map", action="store_false",
                     help="fit the pressurising stage linear in the pressure only, as the "
                          "paper does; without this flag identification also tries Wiener "
                          "output maps and keeps one that fits better (docs/model.md, the "
                          "output map)")
    idf.add_argument("--tail", type=tail_arg, default=None, metavar="auto|S",
                     help="how long each pressurising record runs on after the motor stops, "
                          "in seconds, while the reducing valve stays closed; auto (the "
                          "default): each candidate tried, the best fit of what follows the "
                          "stop kept (docs/model.md, records after the motor stops); a tail "
                          "of zero gives the paper's records")
    idf.add_argument("--map", action="append", metavar="NAME=CHANNEL",
                     help="which recorded channel is t, motor_pwm, valve_pwm or pressure")
    idf.add_argument("--method", choices=list(METHODS), default=DEFAULT_METHOD,
                     help="ls: batch least squares, rls: RLS (eqs 15-16) "
                          "(default: %(default)s)")
    idf.add_argument("--json", action="store_true", help="print the result as JSON")
    idf.add_argument("--bench", action="store_true",
                     help="run the virtual test bench on the built-in plant")
    idf.add_argument("--out", metavar="DIR|FILE.toml",
                     help="FILE.toml: write the identified models as a model file (both "
                          "stages without --stage); with --bench, DIR: write data, figures "
                          "and model.toml here")
    idf.add_argument("--params", metavar="FILE", help="with --bench: plant parameters (TOML)")
    idf.add_argument("--seed", type=seed_arg, default=0,
                     help="with --bench: sensor-noise seed (default %(default)s)")
    idf.add_argument("--coast-runs", action="store_true",
                     help="with --bench: add the coast runs to the paper's plan (short "
                          "full-PWM pulses and runs to a few MPa from rest, each followed by "
                          "a rest), which give the coast gain its schedule for the coast "
                          "stop's full rise (docs/model.md, the coast stop)")
    idf.add_argument("--physical", metavar="FILE.toml",
                     help="fit the plant's physical parameters (eqs 1-8) to the record "
                          "instead, and write them as a parameter file for ehb simulate "
                          "--controller pmpc --physical FILE.toml; what is not fitted comes "
                          "from --params (docs/model.md, physical-model predictive "
                          "control)")
    idf.set_defaults(func=cmd_identify)


def _rcp_parents() -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    """The options every ``ehb rcp`` part takes, and those of the parts on a real bus."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    common.add_argument("--seed", type=seed_arg, default=0,
                        help="sensor-noise seed (default %(default)s)")
    common.add_argument("--duration", type=positive_float, metavar="S",
                        help="length of the run (default: the maneuver's; plant: "
                             f"{RCP_PLANT_RUN_S / 3600:g} h)")
    common.add_argument("--log", metavar="FILE.mf4", help="log this part to ASAM MDF4")
    common.add_argument("--realtime", action="store_true",
                        help="run each part in the real-time class: SCHED_FIFO, a core of its "
                             "own (run), memory locked; needs root or CAP_SYS_NICE, and says "
                             "what the system refused")
    bus_args = argparse.ArgumentParser(add_help=False)
    bus_args.add_argument("--interface", required=True,
                          help="python-can interface: socketcan, pcan, vector, kvaser, virtual, "
                               "udp_multicast, ...")
    bus_args.add_argument("--channel", required=True, help="python-can channel")
    return common, bus_args


def _add_bench_fault_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fault", action="append", metavar="KIND@T_S[:ARG]",
                   help="inject a fault into the unit at T_S seconds of its run (repeatable; "
                        "kinds as ehb simulate --fault, docs/faults.md; controller-loss: no "
                        "command reaches the unit from then on)")


def _add_supervise_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--supervise", action="store_true",
                   help="run the controller behind the fault supervisor of ehb faults: on a "
                        "detection it asks the unit for its safe state, then for the "
                        "hydraulic fallback (docs/faults.md)")


def _add_rcp(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rcp = sub.add_parser("rcp", help="the real-time bench over CAN",
                         description="Controller and simulated hydraulic unit as separate "
                                     "real-time parts over CAN (python-can).")
    rsub = rcp.add_subparsers(dest="role", required=True)
    common, bus_args = _rcp_parents()
    rp = rsub.add_parser("plant", parents=[common, bus_args],
                         help=f"the simulated unit, paced in real time "
                              f"({1e-3 / PLANT_DT_S:g} kHz)")
    rp.add_argument("--maneuver", choices=MAN_CHOICES,
                    help="for pedal maneuvers: the driver whose pedal angle the unit sends")
    _add_bench_fault_arg(rp)
    rc = rsub.add_parser("controller", parents=[common, bus_args],
                         help="a controller of the library closing the loop over the bus")
    rc.add_argument("--controller", choices=list(CONTROLLERS),
                    help=f"the controller (with --models: {DEFAULT_MODEL_CONTROLLER} unless "
                         "named)")
    add_model_args(rc)
    add_coast_stop_arg(rc)
    rc.add_argument("--maneuver", default="step", choices=MAN_CHOICES,
                    help="(default: %(default)s)")
    _add_supervise_arg(rc)
    rr = rsub.add_parser("run", parents=[common],
                         help="both parts on this machine: two processes on the machine-local "
                              "bus ehb_local (--threads: two threads on a virtual bus)")
    how = rr.add_mutually_exclusive_group()
    how.add_argument("--threads", action="store_true",
                     help="run both parts as threads of one process (they share one "
                          "interpreter lock: more jitter)")
    how.add_argument("--lockstep", action="store_true",
                     help="tick both parts in a fixed order without a clock: the same run "
                          "every time, whatever the load (faults then act by tick)")
    rr.add_argument("--controller", default="gpc-dz", choices=list(CONTROLLERS),
                    help="(default: %(default)s)")
    add_model_args(rr, models_more=" instead of on the simulated plant")
    add_coast_stop_arg(rr)
    rr.add_argument("--maneuver", default="step", choices=MAN_CHOICES,
                    help="(default: %(default)s)")
    rr.add_argument("--brake-assist", action="store_true", help="wrap the controller in eq 24")
    _add_bench_fault_arg(rr)
    _add_supervise_arg(rr)
    rr.add_argument("--controller-log", metavar="FILE.mf4", help="log the controller to MDF4")
    rr.add_argument("--json", action="store_true",
                    help="print the metrics (as ehb simulate) and the bench's counters")
    rcp.set_defaults(func=cmd_rcp)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ehb", description="Electro-hydraulic brake pressure control (Xiong et al. 2018).")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_simulate(sub)
    from ehb.cli_faults import add_parser as _add_faults

    _add_faults(sub)
    _add_reproduce(sub)
    _add_params(sub)
    _add_identify(sub)
    _add_rcp(sub)
    from ehb.cli_fmu import add_parser as _add_fmu

    _add_fmu(sub)
    from ehb.cli_sweep import _add_sweep

    _add_sweep(sub)
    from ehb.cli_design import add_parser as _add_design

    _add_design(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"ehb: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (`ehb ... | head`): what was asked for is done;
        # point stdout at devnull so the interpreter's flush at exit does not fail again
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        # what was written is whole (ehb.io renames finished files into place);
        # the logs are flushed by their owners' finally blocks on the way here
        print("ehb: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
