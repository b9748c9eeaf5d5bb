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
    coast_stop_arg,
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

#: the control period a stand-alone unit counts its command timeout in (``UnitNode``'s)
UNIT_CONTROL_PERIOD_S = 0.01


def _rcp_maneuver(args: argparse.Namespace) -> Maneuver:
    try:
        return make_maneuver(args.maneuver, args.duration, require_event=True)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _controller(args: argparse.Namespace, params: PlantParams) -> Controller:
    """``--controller NAME``, on the models of ``--models FILE.toml`` when given, with
    the coast stop for ``--coast-stop`` (``--full-rise``)."""
    models = load_models_arg(args.models)
    design = load_design_arg(args.design, args.models)
    motor_gpc, valve_gpc = gpc_settings_args(args, design)
    coast_stop = coast_stop_arg(args)
    try:
        if models is None:
            return make_controller(args.controller, params, coast_stop=coast_stop)
        return controller_from_models(args.controller or DEFAULT_MODEL_CONTROLLER, models,
                                      motor_gpc=motor_gpc, valve_gpc=valve_gpc,
                                      prediction=design.prediction if design else None,
                                      coast_stop=coast_stop)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _unit_faults(args: argparse.Namespace, maneuver: Maneuver | None, params: PlantParams,
                 duration_s: float, control_dt_s: float) -> tuple[Any, float | None]:
    """``--fault SPEC ...``: the unit's plant with those faults, and when the controller is
    lost (``ehb.faults.matrix.bench_unit_faults``); ``(None, None)`` without faults."""
    if not getattr(args, "fault", None):
        return None, None
    from ehb.cli_faults import parse_run_faults
    from ehb.faults.matrix import bench_unit_faults

    try:
        faults = parse_run_faults(args.fault, duration_s)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return bench_unit_faults(faults, maneuver, params, args.seed, control_dt_s)


def _supervise(args: argparse.Namespace, ctl: Controller, params: PlantParams) -> Controller:
    """``--supervise``: the controller behind the fault supervisor (``ehb faults``'s)."""
    if not getattr(args, "supervise", False):
        return ctl
    from ehb.faults.matrix import supervised

    return supervised(ctl, params)


def fault_summary(unit: Any, ctrl: Any) -> dict[str, Any]:
    """The bench's fault keys, from the logged events: the controller side's detection
    (its tick's time and detector), and the unit ticks of its safe state and fallback."""
    asked = ctrl.first("safe state requested") if ctrl is not None else None
    detection = None
    if asked is not None:
        detector = asked.text.partition(": ")[2] or None
        detection = {"t_s": round(asked.t_s, 9), "detector": detector}
    safe = unit.first("safe state:") if unit is not None else None
    fallback = unit.first("hydraulic fallback") if unit is not None else None
    return {"detection": detection,
            "unit_safe_tick": None if safe is None else safe.tick,
            "unit_fallback_tick": None if fallback is None else fallback.tick}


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
    from ehb.rcp.run import run_in_process, run_in_processes, run_lockstep

    params = load_params(args.params)
    if args.role == "run":
        if args.realtime and (args.lockstep or args.threads):
            raise UsageError("--realtime runs the two parts as real-time processes; leave out "
                             "--lockstep and --threads")
        maneuver = _rcp_maneuver(args)
        ctl = _controller(args, params)
        if args.brake_assist:
            ctl = BrakeAssist(ctl)
        ctl = _supervise(args, ctl, params)
        plant, lost = _unit_faults(args, maneuver, params, maneuver.duration_s, ctl.dt_s)
        if args.realtime:
            bench = run_in_processes(maneuver, ctl, params, plant=plant, seed=args.seed,
                                     unit_log=args.log, controller_log=args.controller_log,
                                     commands_lost_from_s=lost, realtime=True)
        else:
            run = (run_lockstep if args.lockstep else run_in_process if args.threads
                   else run_in_processes)
            bench = run(maneuver, ctl, params, plant=plant, seed=args.seed, unit_log=args.log,
                        controller_log=args.controller_log, commands_lost_from_s=lost)
        metrics: dict[str, object] = compute_metrics(bench.result, maneuver).to_dict()
        metrics.update(bench.summary())
        if args.fault or args.supervise:
            metrics["faults"] = list(args.fault or [])
            metrics.update(fault_summary(bench.unit, bench.controller))
        if args.json:
            print(json.dumps(jsonable(metrics)))
        else:
            print_metrics(maneuver.name, f"{bench.result.controller} on the bench", metrics)
        return 0
    from ehb.rcp.pacing import make_realtime

    rt = make_realtime() if args.realtime else None
    bus = _bus(args)
    try:
        if args.role == "plant":
            duration = args.duration if args.duration is not None else RCP_PLANT_RUN_S
            pedal = None
            p0 = 0.0
            m = None
            if args.maneuver is not None:
                m = _rcp_maneuver(args)
                pedal, p0 = m.pedal, m.initial_pressure_mpa
            plant, lost = _unit_faults(args, m, params, duration, UNIT_CONTROL_PERIOD_S)
            unit = UnitNode(bus, params, plant=plant, pedal=pedal, initial_pressure_mpa=p0,
                            seed=args.seed, log=args.log, commands_lost_from_s=lost)
            with NoGC():
                rep = unit.run(duration)
            ctrl_rep = None
        else:
            if args.controller is None and args.models is None:
                raise UsageError("ehb rcp controller needs --controller NAME (or --models "
                                 "FILE.toml)")
            maneuver = _rcp_maneuver(args)
            ctl = _supervise(args, _controller(args, params), params)
            node = ControllerNode(bus, ctl, maneuver, params, log=args.log)
            with NoGC():
                ctrl_rep = node.run(maneuver.duration_s)
            rep = None
    finally:
        bus.shutdown()
    from ehb.rcp.nodes import NodeReport

    out = summary(rep or NodeReport(), ctrl_rep or NodeReport())
    if rt is not None:
        out["realtime"] = rt
    if rep is not None and rep.pacing is not None:
        out.update(rep.pacing.to_dict())
    if ctrl_rep is not None and ctrl_rep.pacing is not None:
        out.update(ctrl_rep.pacing.to_dict())
    part = rep if rep is not None else ctrl_rep
    if part is not None:
        out["frames_received"] = part.frames_received
        out["events"] = [f"{e.t_s:.3f} s: {e.text}" for e in part.events[:50]]
        out.update(fault_summary(rep, ctrl_rep))
        if rep is not None and rep.rows:
            out["final_pressure_mpa"] = rep.rows[-1][0]
            out["max_pressure_mpa"] = float(np.nanmax([row[0] for row in rep.rows]))
    print(json.dumps(jsonable(out)))
    return 0
