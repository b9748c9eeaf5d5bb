"""``ehb simulate``: one controller through one maneuver, and its metrics.

    ehb simulate --maneuver NAME | --reference FILE.csv [--controller NAME] [--models FILE.toml
                 [--design FILE.toml]] [--params FILE] [--np N --nu N --gamma G --track N]
                 [--preview | --predict] [--coast-stop] [--full-rise] [--brake-assist] [--vehicle]
                 [--physical FILE.toml] [--fault KIND@T_S] [--plant-fmu FILE.fmu] [--json]
                 [--out DIR]

:func:`run_one` is the run behind it (``ehb.sim.batch`` and the tests compare
against it).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ehb.cli_common import (
    UsageError,
    add_coast_stop_arg,
    add_model_args,
    coast_stop_arg,
    gpc_settings_args,
    load_design_arg,
    load_models_arg,
    load_params,
    nonneg_float,
    np_arg,
    nu_arg,
    out_dir,
    positive_float,
    print_metrics,
    seed_arg,
    simulate_maneuver,
)
from ehb.control.base import Controller
from ehb.control.coast import CoastSettings
from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN, GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.io import jsonable, write_csv, write_json
from ehb.params import PlantParams
from ehb.pedal.assist import BrakeAssist
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.plant.contract import PlantLike
from ehb.sim.controllers import CONTROLLERS, MOTOR_GPC, PlantModels, make_controller
from ehb.sim.loop import SimResult, simulate
from ehb.sim.maneuvers import MANEUVERS, STEP_TARGET_MPA, Maneuver, make_maneuver
from ehb.sim.metrics import compute_metrics
from ehb.sim.model_file import DEFAULT_MODEL_CONTROLLER, controller_from_models
from ehb.sim.stopping import DEFAULT_SPEED_KM_H

if TYPE_CHECKING:
    from ehb.design.file import ControllerDesign

#: every maneuver name ``--maneuver`` takes
MAN_CHOICES = [*MANEUVERS, *PEDAL_MANEUVERS]


def run_one(maneuver: Maneuver, controller_name: str, params: PlantParams,
            seed: int = 0, dead_zone: bool = False, motor_gpc: GPCSettings | None = None,
            preview: bool = False, brake_assist: bool = False,
            models: PlantModels | None = None,
            faults: Sequence[str] = (),
            plant: PlantLike | None = None,
            valve_gpc: GPCSettings | None = None,
            predict: bool | PredictionSettings = False,
            coast_stop: bool | CoastSettings = False,
            physical: PlantParams | None = None) -> tuple[SimResult, dict[str, object]]:
    """Simulate one controller through one maneuver; the result and its metrics.

    ``faults`` (``KIND@T_S[:ARG]`` specs, docs/faults.md) run the plant with those faults.
    ``plant`` (a plant FMU, ``ehb.fmi.plant_fmu``) replaces the library plant.

    ``models`` (from a model file) gives the GPC controllers their models
    instead of an identification of ``params``' plant; ``valve_gpc`` (from a
    controller file, with ``motor_gpc``) the valve channel's settings;
    ``predict`` (``--predict``, or a controller file's settings) has the GPCs
    predict the reference from its rate; ``coast_stop`` (``--coast-stop``, or its
    settings for ``--full-rise``) adds the
    coast stop (``ehb.control.coast``) to a GPC; ``physical`` (``--physical``,
    a fit of ``ehb identify --physical``) is the ``pmpc`` controller's model
    (without it, ``params``). Step maneuvers also
    report ``t90_optimal_s``: the t90 of the full-motor run on the same plant
    (the physical limit).
    """
    controller: Controller
    if predict and preview:
        raise ValueError("give either --preview (the future reference, known) or --predict "
                         "(predicted from its rate), not both")
    prediction = (predict if isinstance(predict, PredictionSettings)
                  else PredictionSettings() if predict else None)
    if controller_name == "pmpc":
        given = [flag for flag, on in (("--models", models is not None),
                                       ("--dead-zone", dead_zone),
                                       ("--np/--nu/--gamma/--track", motor_gpc is not None
                                        or valve_gpc is not None),
                                       ("--preview", preview), ("--predict", bool(predict)),
                                       ("--coast-stop/--full-rise", coast_stop is not False))
                 if on]
        if given:
            raise ValueError(f"{', '.join(given)} apply to the GPC and PID controllers, not "
                             "to pmpc (it has eq 40's band and its own reference prediction "
                             "built in; its model is --physical): drop them")
    if physical is not None:
        if controller_name != "pmpc":
            raise ValueError(f"--physical gives the pmpc controller its model; it does not "
                             f"apply to {controller_name}: add --controller pmpc")
        from ehb.control.pmpc import PhysicalMPC

        controller = PhysicalMPC(physical)
    elif models is not None:
        controller = controller_from_models(controller_name, models, dead_zone=dead_zone,
                                            motor_gpc=motor_gpc,
                                            preview=maneuver.reference if preview else None,
                                            valve_gpc=valve_gpc, prediction=prediction,
                                            coast_stop=coast_stop)
    else:
        controller = make_controller(controller_name, params, dead_zone=dead_zone,
                                     motor_gpc=motor_gpc,
                                     preview=maneuver.reference if preview else None,
                                     prediction=prediction, coast_stop=coast_stop)
    if brake_assist:
        if maneuver.pedal is None:
            raise ValueError("--brake-assist needs a pedal maneuver (pedal-...): it acts on "
                             "the pedal speed")
        controller = BrakeAssist(controller)
    if faults:
        if plant is not None:
            raise ValueError("--fault acts on ehb's own plant; leave it out with --plant-fmu")
        from ehb.cli_faults import faulty_plant

        plant = faulty_plant(faults, maneuver, params, seed, controller.dt_s)
    result = simulate(maneuver, controller, params, seed=seed, plant=plant)
    metrics: dict[str, object] = compute_metrics(result, maneuver).to_dict()
    if result.pedal is not None:
        metrics["pedal_start_s"] = result.pedal.pedal_start_s
        metrics["ba_trigger_s"] = result.ba_trigger_s
    if maneuver.is_step and maneuver.step_target_mpa is not None:
        from ehb.sim.limits import UnreachableTarget, time_optimal_t90

        try:
            metrics["t90_optimal_s"] = time_optimal_t90(params, maneuver.step_target_mpa)
        except UnreachableTarget as exc:    # a valid plant that is too weak: say so, go on
            metrics["t90_optimal_s"] = None
            metrics["t90_optimal_reason"] = str(exc)
    return result, metrics


def _prediction_arg(flag: bool, design: ControllerDesign | None) -> bool | PredictionSettings:
    """``--predict``, or a controller file's prediction settings."""
    if design is not None and design.prediction is not None:
        return design.prediction
    return flag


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
        for name in [*MANEUVERS, *PEDAL_MANEUVERS]:
            print(f"  {name:20s} {make_maneuver(name).description}")
        print("controllers:")
        for name in CONTROLLERS:
            print(f"  {name}")
        return 0
    params = load_params(args.params)
    models = load_models_arg(args.models)
    design = load_design_arg(args.design, args.models)
    motor_gpc, valve_gpc = gpc_settings_args(args, design)
    controller = args.controller or (DEFAULT_MODEL_CONTROLLER if models is not None else "pid")
    try:
        maneuver = simulate_maneuver(args.maneuver, args.reference, args.duration, args.target)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    made = args.out is not None and not Path(args.out).exists()
    if args.out is not None:
        # a bad --out fails before the run, not after; bad input above leaves no folder
        out_dir(args.out)
    try:
        result, metrics = _run(args, maneuver, controller, params, models, design, motor_gpc,
                               valve_gpc)
    except BaseException:
        if made and not any(Path(args.out).iterdir()):
            Path(args.out).rmdir()          # a run refused or failed leaves no empty folder
        raise
    if args.out is not None:
        written = write_run(Path(args.out), result, metrics)
        if not args.json:
            for p in written:
                print(f"wrote {p}")
    if args.json:
        print(json.dumps(jsonable(metrics)))
    else:
        print_metrics(result.maneuver, result.controller, metrics)
    return 0


def _run(args: argparse.Namespace, maneuver: Maneuver, controller: str, params: PlantParams,
         models: PlantModels | None, design: ControllerDesign | None,
         motor_gpc: GPCSettings | None, valve_gpc: GPCSettings | None
         ) -> tuple[SimResult, dict[str, Any]]:
    """The run of ``ehb simulate`` and its metrics; a ValueError becomes a UsageError."""
    try:
        from ehb.cli_fmu import plant_fmu_arg

        with plant_fmu_arg(args) as plant_fmu:
            result, metrics = run_one(maneuver, controller, params, args.seed, args.dead_zone,
                                      motor_gpc, args.preview, args.brake_assist,
                                      models, args.fault or (), plant=plant_fmu,
                                      valve_gpc=valve_gpc,
                                      predict=_prediction_arg(args.predict, design),
                                      coast_stop=coast_stop_arg(args),
                                      physical=_physical_arg(args.physical))
        if args.vehicle:
            from ehb.sim.stopping import vehicle_metrics
            from ehb.vehicle import VehicleParams

            metrics.update(vehicle_metrics(result, VehicleParams(road=args.road),
                                           args.speed_kmh))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return result, metrics


def _physical_arg(path: str | None) -> PlantParams | None:
    """``--physical FILE.toml``: the pmpc controller's model, or ``None``."""
    if path is None:
        return None
    try:
        return load_params(path)
    except UsageError as exc:
        raise UsageError(f"--physical: {exc}") from None


def _add_simulate(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    sim = sub.add_parser("simulate", help="run one controller through one maneuver",
                         description="Run one controller through one maneuver on the "
                                     "simulated plant and report its metrics.")
    sim.add_argument("--maneuver", choices=MAN_CHOICES,
                     help="reference profile, or a driver pedal maneuver (step if neither "
                          "this nor --reference is given)")
    sim.add_argument("--reference", metavar="FILE.csv",
                     help="a reference of your own instead of --maneuver: columns "
                          "t,pressure_ref (s, MPa) or t,pedal_travel_mm (s, mm; through the "
                          "pedal chain)")
    sim.add_argument("--controller", choices=list(CONTROLLERS),
                     help=f"controller (pid; with --models, {DEFAULT_MODEL_CONTROLLER})")
    add_model_args(sim, models_more=" instead of on the simulated plant; --params stays the "
                                    "plant simulated",
                   design_more="; --np/--nu/--gamma change its motor channel")
    sim.add_argument("--dead-zone", action="store_true",
                     help="put the controller behind the eq-40 error dead zone (pid -> pid-dz)")
    sim.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file")
    sim.add_argument("--physical", metavar="FILE.toml",
                     help="with --controller pmpc: its model, the physical parameters "
                          "fitted by ehb identify --physical; without it pmpc predicts with "
                          "the simulated plant's own")
    sim.add_argument("--target", type=positive_float, metavar="MPA",
                     help=f"step target pressure in MPa (step only; default {STEP_TARGET_MPA:g})")
    sim.add_argument("--duration", type=positive_float, metavar="S",
                     help="length of the run in seconds (default: the maneuver's)")
    sim.add_argument("--seed", type=seed_arg, default=0,
                     help="sensor-noise seed (default %(default)s)")
    sim.add_argument("--np", type=np_arg, metavar="N",
                     help=f"GPC prediction horizon of the motor channel, {NP_MIN}..{NP_MAX} "
                          f"(default {MOTOR_GPC.Np})")
    sim.add_argument("--nu", type=nu_arg, metavar="N",
                     help=f"GPC control horizon of the motor channel, {NU_MIN}..{NU_MAX} "
                          f"(default {MOTOR_GPC.Nu})")
    sim.add_argument("--gamma", type=nonneg_float, metavar="G",
                     help=f"GPC control weight of the motor channel (default {MOTOR_GPC.gamma})")
    off = GPCSettings()
    sim.add_argument("--track", type=int, metavar="N",
                     help=f"with --predict: the motor GPC's tracking mode, two input levels N "
                          f"steps apart while the reference moves faster than "
                          f"{off.track_rate_mpa_s:g} MPa/s ({off.track_ramp_steps}: off; ehb "
                          f"design --predict --track tries it; docs/model.md, reference "
                          f"prediction)")
    sim.add_argument("--preview", action="store_true",
                     help="GPCs see the future reference (default: held constant)")
    sim.add_argument("--predict", action="store_true",
                     help="GPCs predict the reference from its own recent rate (no preview; "
                          "docs/model.md, reference prediction)")
    add_coast_stop_arg(sim)
    sim.add_argument("--brake-assist", action="store_true",
                     help="add brake assist (eq 24) to the controller; pedal maneuvers only")
    sim.add_argument("--vehicle", action="store_true",
                     help="brake a car with the run's wheel pressure (ehb.vehicle) and add "
                          "stopping distance and time, MFDD, time to decelerate, wheel lock")
    sim.add_argument("--road", choices=["dry", "wet"], default="dry",
                     help="with --vehicle: the road's Burckhardt law (default: %(default)s)")
    sim.add_argument("--speed-kmh", type=positive_float, default=DEFAULT_SPEED_KM_H,
                     metavar="KMH",
                     help="with --vehicle: initial speed in km/h (default: %(default)s)")
    sim.add_argument("--out", metavar="DIR",
                     help="write timeseries.csv, plot.png and metrics.json into DIR")
    sim.add_argument("--plant-fmu", metavar="FILE.fmu",
                     help="run against this FMI co-simulation plant FMU (fmpy), stepped at "
                          "the plant tick, instead of ehb's plant")
    sim.add_argument("--map", action="append", metavar="NAME=VARIABLE",
                     help="with --plant-fmu: the FMU's variable for motor_pwm, valve_pwm, "
                          "pressure_mpa, pressure_true_mpa, motor_current_a or "
                          "initial_pressure_mpa")
    sim.add_argument("--fault", action="append", metavar="KIND@T_S[:ARG]",
                     help="inject a fault at T_S seconds (repeatable; kinds: ehb faults "
                          "--help, docs/faults.md)")
    sim.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    sim.add_argument("--list", action="store_true", help="list maneuvers and controllers")
    sim.set_defaults(func=cmd_simulate)
