"""``ehb design MODEL.toml --out controller.toml``: the GPC pair tuned for a model file.

    ehb design MODEL.toml --out FILE.toml [--np N] [--nu N] [--gamma G]
               [--noise MPA] [--seed N] [--top K] [--json] [--quiet]

Searches both GPC channels' settings by closed-loop runs of the identified
models over the stated uncertainty set and maneuvers (docs/design.md), prints
the ranked candidates and writes the best as a controller file for
``ehb simulate --models MODEL.toml --design FILE.toml``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from ehb.cli_common import UsageError, nonneg_float, np_arg, nu_arg, seed_arg
from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN
from ehb.design.cost import W_EFFORT, W_OVERSHOOT, W_RMS, W_STARTS, W_SWITCHES
from ehb.design.search import MOTOR_GRID, TRACK_GRID, VALVE_GRID, W_WORST, DesignResult
from ehb.design.surrogate import NOISE_MPA
from ehb.io import jsonable

TOP = 10


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    ds = sub.add_parser(
        "design", help="tune the GPC pair for a model file (writes a controller file)",
        description="Search the GPC pair's settings (motor: Np, Nu, gamma, observer pole; "
                    "valve: Np, gamma) by closed-loop simulation of the identified models "
                    "against a model-uncertainty set (gain x0.7/x1.3, slow pole, delay +-1, "
                    "input maps +-0.03 PWM, two corners) on steps, a release, a ramp and a "
                    "sine; print the ranked candidates and write the best.",
        epilog="cost per run: (t90/t90_full - 1) + 0.2 overshoot_% + 2 rms_MPa + 0.01 starts "
               "+ 0.002 valve switches + 0.05 effort_s; a candidate's: 0.5 mean + 0.5 worst "
               "over the uncertainty set (docs/design.md).")
    ds.add_argument("models", metavar="MODEL.toml",
                    help="a model file with both stages (ehb identify DATA --out FILE.toml)")
    ds.add_argument("--out", metavar="FILE.toml",
                    help="write the chosen settings as a controller file")
    ds.add_argument("--np", type=np_arg, metavar="N",
                    help=f"fix the motor channel's prediction horizon ({NP_MIN}..{NP_MAX})")
    ds.add_argument("--nu", type=nu_arg, metavar="N",
                    help=f"fix the motor channel's control horizon ({NU_MIN}..{NU_MAX}; the "
                         f"search covers {' and '.join(f'{n:g}' for n in MOTOR_GRID['Nu'])})")
    ds.add_argument("--gamma", type=nonneg_float, metavar="G",
                    help="fix the motor channel's control weight")
    ds.add_argument("--noise", type=nonneg_float, default=NOISE_MPA, metavar="MPA",
                    help="pressure sensor noise sigma of the design runs (default %(default)s)")
    ds.add_argument("--seed", type=seed_arg, default=0,
                    help="seed of the design runs' sensor noise (default %(default)s)")
    ds.add_argument("--top", type=int, default=TOP, metavar="K",
                    help="candidates printed (default %(default)s)")
    ds.add_argument("--predict", action="store_true",
                    help="the designed controller predicts the reference from its own rate "
                         "(no preview; the file gets a [prediction] table)")
    ds.add_argument("--track", action="store_true",
                    help="with --predict: also try the motor channel's tracking mode (two "
                         "input levels on a line while the reference moves; kept if it costs "
                         "less; docs/model.md, reference prediction)")
    ds.add_argument("--json", action="store_true",
                    help="print the design (chosen settings, every candidate) as one JSON object")
    ds.add_argument("--quiet", action="store_true", help="no progress line")
    ds.set_defaults(func=cmd_design)


def _fmt(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"
    return str(x)


def print_table(result: DesignResult, top: int) -> None:
    """The ranked candidates, best first."""
    cols = [("motor_np", "Np"), ("motor_nu", "Nu"), ("motor_gamma", "gamma"),
            ("motor_observer_pole", "T pole"), ("motor_track_ramp_steps", "track"),
            ("valve_np", "vNp"), ("valve_gamma", "vgamma"), ("cost", "cost"),
            ("cost_nominal", "J nom"), ("cost_worst", "J worst"),
            ("nominal_overshoot_pct", "OS% nom"), ("worst_overshoot_pct", "OS% worst"),
            ("nominal_t90_ratio", "t90x nom"), ("worst_t90_ratio", "t90x worst"),
            ("nominal_rms_mpa", "rms nom"), ("worst_motor_starts", "starts")]
    print("rank " + " ".join(f"{h:>9s}" for _, h in cols))
    for i, c in enumerate(result.ranked[:top], 1):
        row = c.row()
        print(f"{i:4d} " + " ".join(f"{_fmt(row[k]):>9s}" for k, _ in cols))


def design_json(result: DesignResult, model_path: str, sha: str, out: str | None
                ) -> dict[str, object]:
    """``ehb design --json``'s object."""
    best = result.best
    return {
        "model_file": model_path, "model_sha256": sha, "out": out,
        "controller": "gpc-dz",
        "chosen": best.row(),
        "fixed": result.fixed,
        "candidates": [c.row() for c in result.ranked],
        "uncertainty": [p.name for p in result.uncertainty],
        "maneuvers": [m.name for m in result.maneuvers],
        "noise_mpa": result.noise_mpa,
        "prediction": (None if result.chosen_prediction is None
                       else dataclasses.asdict(result.chosen_prediction)),
        "cost_weights": {"t90_ratio": 1.0, "overshoot_pct": W_OVERSHOOT, "rms_mpa": W_RMS,
                         "motor_starts": W_STARTS, "valve_switches": W_SWITCHES,
                         "effort_s": W_EFFORT, "worst_share": W_WORST},
        "grid": {"motor": MOTOR_GRID, "valve": VALVE_GRID,
                 "track_ramp_steps": list(TRACK_GRID)},    # tried with --track
    }


def cmd_design(args: argparse.Namespace) -> int:
    from ehb.design.file import design_of, write_design
    from ehb.design.search import design
    from ehb.ident.modelfile import sha256_of
    from ehb.sim.model_file import load_plant_models

    if args.top < 1:
        raise UsageError(f"--top must be >= 1, got {args.top}")
    if args.out is not None:                 # a bad --out fails before the search, not after
        from ehb.io import OutputError, check_writable_file

        if Path(args.out).suffix.lower() != ".toml":
            raise UsageError(f"--out {args.out}: a controller file is TOML; give the file "
                             "the suffix .toml")
        try:
            check_writable_file(Path(args.out), "--out")
        except OutputError as exc:
            raise UsageError(str(exc)) from None
    try:
        models = load_plant_models(args.models)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    sha = sha256_of(args.models)

    def progress(done: int, total: int) -> None:
        if not args.quiet and not args.json and sys.stderr.isatty():
            print(f"\rdesign: {done}/{total} candidates", end="", file=sys.stderr, flush=True)

    try:
        from ehb.control.prediction import PredictionSettings

        result = design(models, np_=args.np, nu=args.nu, gamma=args.gamma, noise_mpa=args.noise,
                        seed=args.seed, progress=progress,
                        prediction=PredictionSettings() if args.predict else None,
                        track=args.track)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not args.quiet and not args.json and sys.stderr.isatty():
        print(file=sys.stderr)
    written = None
    if args.out is not None:
        written = str(write_design(args.out, design_of(result, Path(args.models).name, sha)))
    if args.json:
        print(json.dumps(jsonable(design_json(result, args.models, sha, written))))
        return 0
    print(f"design of gpc-dz for {args.models} ({len(result.ranked)} candidates x "
          f"{len(result.uncertainty)} models x {len(result.maneuvers)} maneuvers)")
    print("uncertainty set: " + "; ".join(p.name for p in result.uncertainty))
    print("maneuvers: " + "; ".join(m.name for m in result.maneuvers))
    print_table(result, args.top)
    m, v = result.motor, result.valve
    p = result.chosen_prediction
    pred = "" if p is None else f"; prediction horizon {p.horizon_s:g} s, lead {p.lead_s:g} s"
    track = (f" tracking mode {m.track_ramp_steps} steps above {m.track_rate_mpa_s:g} MPa/s"
             if m.track_ramp_steps else "")
    print(f"chosen: motor Np={m.Np} Nu={m.Nu} gamma={m.gamma:g} "
          f"T pole={m.observer_pole:g}{track}; "
          f"valve Np={v.Np} Nu={v.Nu} gamma={v.gamma:g}{pred}; cost {result.best.cost:.4g}")
    if written is not None:
        print(f"wrote {written}")
    return 0
