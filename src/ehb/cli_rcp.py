"""``ehb rcp``: the real-time bench parts and the in-process run."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from ehb.cli_common import (
    RCP_PLANT_RUN_S,
    UsageError,
    check_logs,
    gpc_settings_args,
    load_design_arg,
    load_models_arg,
    load_params,
    print_metrics,
)
from ehb.control.base import Controller
from ehb.io import jsonable
from ehb.params import PlantParams
from ehb.pedal.assist import BrakeAssist
from ehb.sim.controllers import make_controller
from ehb.sim.maneuvers import Maneuver, make_maneuver
from ehb.sim.metrics import compute_metrics
from ehb.sim.model_file import DEFAULT_MODEL_CONTROLLER, controller_from_models


def _rcp_maneuver(args: argparse.Namespace) -> Maneuver:
    try:
        return make_maneuver(args.maneuver, args.duration, require_event=True)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _controller(args: argparse.Namespace, params: PlantParams) -> Controller:
    """``--controller NAME``, on the models of ``--models FILE.toml`` when given."""
    models = load_models_arg(args.models)
    design = load_design_arg(args.design, args.models)
    motor_gpc, valve_gpc = gpc_settings_args(args, design)
    try:
        if models is None:
            return make_controller(args.controller, params)
        return controller_from_models(args.controller or DEFAULT_MODEL_CONTROLLER, models,
                                      motor_gpc=motor_gpc, valve_gpc=valve_gpc,
                                      prediction=design.prediction if design else None)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _bus(args: argparse.Namespace) -> Any:
    import can

    try:
        return can.Bus(interface=args.interface, channel=args.channel,
                       receive_own_messages=False)
    except Exception as exc:  # python-can raises many kinds
        raise UsageError(f"cannot open the CAN bus (interface {args.interface!r}, channel "
                         f"{args.channel!r}): {exc}") from None


def cmd_rcp(args: argparse.Namespace) -> int:
    """Check the logs before the run; a log that cannot be written fails the command."""
    from ehb.rcp.mdflog import LogError

    check_logs(log=args.log, controller_log=getattr(args, "controller_log", None))
    try:
        return _cmd_rcp(args)
    except LogError as exc:
        raise UsageError(f"{exc}; the run ended without its log") from None


def _cmd_rcp(args: argparse.Namespace) -> int:
    from ehb.rcp.nodes import ControllerNode, UnitNode, summary
    from ehb.rcp.pacing import NoGC
    from ehb.rcp.run import run_in_process, run_in_processes

    params = load_params(args.params)
    if args.role == "run":
        maneuver = _rcp_maneuver(args)
        ctl = _controller(args, params)
        if args.brake_assist:
            ctl = BrakeAssist(ctl)
        run = run_in_process if args.threads else run_in_processes
        bench = run(maneuver, ctl, params, seed=args.seed, unit_log=args.log,
                    controller_log=args.controller_log)
        metrics: dict[str, object] = compute_metrics(bench.result, maneuver).to_dict()
        metrics.update(bench.summary())
        if args.json:
            print(json.dumps(jsonable(metrics)))
        else:
            print_metrics(maneuver.name, f"{bench.result.controller} on the bench", metrics)
        return 0
    bus = _bus(args)
    try:
        if args.role == "plant":
            duration = args.duration if args.duration is not None else RCP_PLANT_RUN_S
            pedal = None
            p0 = 0.0
            if args.maneuver is not None:
                m = _rcp_maneuver(args)
                pedal, p0 = m.pedal, m.initial_pressure_mpa
            unit = UnitNode(bus, params, pedal=pedal, initial_pressure_mpa=p0, seed=args.seed,
                            log=args.log)
            with NoGC():
                rep = unit.run(duration)
            ctrl_rep = None
        else:
            if args.controller is None and args.models is None:
                raise UsageError("ehb rcp controller needs --controller NAME (or --models "
                                 "FILE.toml)")
            maneuver = _rcp_maneuver(args)
            ctl = _controller(args, params)
            node = ControllerNode(bus, ctl, maneuver, params, log=args.log)
            with NoGC():
                ctrl_rep = node.run(maneuver.duration_s)
            rep = None
    finally:
        bus.shutdown()
    from ehb.rcp.nodes import NodeReport

    out = summary(rep or NodeReport(), ctrl_rep or NodeReport())
    if rep is not None and rep.pacing is not None:
        out.update(rep.pacing.to_dict())
    if ctrl_rep is not None and ctrl_rep.pacing is not None:
        out.update(ctrl_rep.pacing.to_dict())
    part = rep if rep is not None else ctrl_rep
    if part is not None:
        out["frames_received"] = part.frames_received
        out["events"] = [f"{e.t_s:.3f} s: {e.text}" for e in part.events[:50]]
        if rep is not None and rep.rows:
            out["final_pressure_mpa"] = rep.rows[-1][0]
            out["max_pressure_mpa"] = float(np.nanmax([row[0] for row in rep.rows]))
    print(json.dumps(jsonable(out)))
    return 0
