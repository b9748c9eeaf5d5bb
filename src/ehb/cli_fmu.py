"""``ehb fmu export plant|controller`` and the plant FMU of ``ehb simulate --plant-fmu``.

    ehb fmu export plant --out ehb_plant.fmu [--params FILE]
    ehb fmu export controller --out ehb_ctrl.fmu [--controller NAME] [--brake-assist]
                   [--params FILE] [--models FILE.toml [--design FILE.toml]]
"""

from __future__ import annotations

import argparse
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from ehb.cli_common import UsageError, add_model_args, load_params
from ehb.sim.controllers import CONTROLLERS


def plant_fmu_arg(args: argparse.Namespace) -> AbstractContextManager[Any]:
    """The ``--plant-fmu`` plant (closed on leaving), or ``None`` without the option."""
    if getattr(args, "plant_fmu", None) is None:
        if getattr(args, "map", None):
            raise ValueError("--map names the variables of a plant FMU; give --plant-fmu too")
        return nullcontext(None)
    from ehb.fmi.plant_fmu import FmuPlant, parse_map

    return FmuPlant(args.plant_fmu, parse_map(args.map), start_values={"seed": args.seed})


def cmd_fmu(args: argparse.Namespace) -> int:
    from ehb.fmi.export import export_controller, export_plant

    params = load_params(args.params)
    out = Path(args.out)
    if out.suffix != ".fmu":
        raise UsageError(f"--out {args.out}: an FMU's name ends in .fmu (e.g. ehb_plant.fmu)")
    if out.is_dir():
        raise UsageError(f"--out {args.out} is a folder; give the FMU's file name")
    try:
        if args.part == "plant":
            written = export_plant(out, params)
        else:
            written = export_controller(out, args.controller, params, args.brake_assist,
                                        models=args.models, design=args.design)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {written}")
    return 0


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    fmu = sub.add_parser("fmu", help="FMI co-simulation FMUs of the plant and controllers",
                         description="Export ehb's plant or a controller as an FMI "
                                     "co-simulation FMU (pythonfmu; the host needs Python "
                                     "with ehb installed).")
    fsub = fmu.add_subparsers(dest="action", required=True)
    exp = fsub.add_parser("export", help="write an FMU")
    esub = exp.add_subparsers(dest="part", required=True)
    plant = esub.add_parser("plant", help="the plant: PWM in; pressures, current, speed out")
    ctrl = esub.add_parser("controller",
                           help="a controller: reference and measured pressure in, PWM out, "
                                "at its own interval")
    ctrl.add_argument("--controller", default="gpc-dz", choices=list(CONTROLLERS),
                      help="the controller (default: %(default)s)")
    ctrl.add_argument("--brake-assist", action="store_true",
                      help="add brake assist (eq 24); the FMU then reads pedal travel and speed")
    add_model_args(ctrl, models_more="; it travels inside the FMU")
    for p in (plant, ctrl):
        p.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU to write")
        p.add_argument("--params", metavar="FILE",
                       help="plant parameters from a TOML file (the plant's defaults; the "
                            "plant the controller's GPC models are identified on)")
        p.set_defaults(func=cmd_fmu)
