"""Controllers by CLI name, wired to the plant the paper's way.

``pid``, ``pid-dz``: motor PID and valve PI (no dead zone / behind eq 40).
``gpc``, ``gpc-dz``: the constrained GPC pair (motor at 10 ms on eq 17's model,
valve at 20 ms on eq 18's log model), without / with the error dead zone.
``stgpc-dz``: the same with FFRLS self-tuning of the motor model.
``relay``: full motor PWM below ref - 0.2 MPa, full valve PWM above ref + 0.2 MPa
(``ehb.control.relay``), the full-power bound of a plant.

The GPC's models and input maps are what ``ehb identify --bench`` finds on the
plant (identified once per parameter set and cached), so a user's parameter
file gives controllers identified on that plant. The PID uses the plant's
nominal maps (what a designer reads off the data sheets).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from ehb.control.base import Controller
from ehb.control.coast import CoastSettings, CoastStop
from ehb.control.gpc import GPC, GPCSettings
from ehb.control.pid import MotorPID, PIDSettings, ValvePI
from ehb.control.prediction import PredictionSettings
from ehb.control.relay import Relay, RelaySettings
from ehb.control.selftuning import SelfTuningGPC
from ehb.control.split import MotorValveController
from ehb.control.supervisor import NO_DEAD_ZONE, ErrorDeadZone
from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap
from ehb.params import PlantParams
from ehb.plant.nominal import motor_map, valve_map

if TYPE_CHECKING:
    from ehb.ident.coast import CoastGain
    from ehb.ident.identify import StageResult
    from ehb.ident.modelfile import ModelFile
    from ehb.ident.zero import SensorZero

MOTOR_DT_S = 0.01   # pressurising controller interval (docs/model.md §1)
VALVE_DT_S = 0.02   # depressurising controller interval, one valve PWM period

#: motor PID gains on MPa; tuned on the default plant for a fast 8 MPa step
#: with little overshoot (grid search over kp, ki, kd on the step and track runs)
MOTOR_PID = PIDSettings(kp=0.2, ki=0.5, kd=0.01, dt_s=MOTOR_DT_S)
#: valve PI gains on ln(MPa): the release loop d ln y/dt ~ -5.5 uv (eq 18)
VALVE_PI = PIDSettings(kp=2.0, ki=4.0, kd=0.0, dt_s=VALVE_DT_S)

#: The motor GPC. The paper chose Np = 8, Nu = 2 (Figure 20); on this plant that
#: overshoots an 8 MPa step by about 4 %, because Nu = 2 plans a late cut that
#: the delayed pump flow overruns. Nu = 1 with a horizon past the dead time and
#: the motor's run-down (d + 1 .. d + 13, 60-180 ms) keeps it under 2 % at 1.12x
#: the time-optimal rise (see ``ehb reproduce``). ``--np 8 --nu 2`` gives the
#: paper's choice. T = (1 - 0.8 z^-1)^2 against sensor noise; on a restart the
#: past input is the holding input y/K (``hold_start``).
MOTOR_GPC = GPCSettings(Np=13, Nu=1, gamma=1.0, observer_pole=0.8, hold_start=True)
#: The valve GPC on the log model: Np near the delay (Figure 21), Nu = 1.
VALVE_GPC = GPCSettings(Np=2, Nu=1, gamma=0.01, observer_pole=0.8)


#: The dead zone of the "-dz" controllers: eq 40 with km = kv = 5 %, the motor
#: latched so that once started it runs until the pressure meets the reference
#: (on a slow pedal ramp it runs through instead of restarting every 5 %; the
#: valve is not latched: its delayed release would undershoot and start the
#: motor), and
#: at least 0.05 MPa wide (2.5 sensor-noise sigmas: near a zero reference the
#: relative band alone would let noise start the motor); a marginal start must
#: be asked for on 2 steps in a row (one noisy sample cannot start the motor).
#: ``ErrorDeadZone()`` (no latch, no floor, confirm 1) is eq 40 as printed.
DEAD_ZONE = ErrorDeadZone(latch_motor=True, floor_mpa=0.05, confirm=2)
#: the dead zone's floor in noise standard deviations: 0.05 MPa is 2.5 of the built-in
#: sensor's 0.02 MPa; a noisier sensor measured at rest gets a wider floor (§29)
FLOOR_SIGMAS = 2.5


def dead_zone_for(models: PlantModels) -> ErrorDeadZone:
    """``DEAD_ZONE`` with its floor at least ``FLOOR_SIGMAS`` of the sensor noise the
    models' record measured at rest (docs/model.md §29)."""
    floor = FLOOR_SIGMAS * models.sensor_noise_mpa
    return DEAD_ZONE if floor <= DEAD_ZONE.floor_mpa else replace(DEAD_ZONE, floor_mpa=floor)


@dataclass(frozen=True)
class PlantModels:
    """What identification gives the controllers: both models and both maps.

    ``motor_output_map`` is the pressurising stage's Wiener output map
    (``ehb.maps.OutputMap``, docs/model.md §26): ``motor_model`` is then in
    ``z = g(y)``; ``None`` for the paper's stage, linear in the pressure.
    ``motor_coast_gain`` is that stage's coast gain (``ehb.ident.coast``,
    docs/model.md §28), what the coast stop needs; ``None``: not measured.
    ``sensor_zero_mpa`` is what the controllers subtract from every reading
    (``ehb.ident.zero.SensorZero.correction_mpa``, docs/model.md §29; 0: none)
    and ``sensor_noise_mpa`` the sensor's noise at rest there (0: not measured).
    ``motor_coast_schedule`` is the coast gain's schedule (knots and gains,
    ``ehb.ident.coast``), which the coast stop's full rise uses; ``None``: the
    record's stops did not span the predicted ends (no coast runs), and the
    one gain holds everywhere.
    """

    motor_model: ARXModel
    motor_map: InputMap
    valve_model: ARXModel
    valve_map: InputMap
    motor_output_map: OutputMap | None = None
    motor_coast_gain: float | None = None
    sensor_zero_mpa: float = 0.0
    sensor_noise_mpa: float = 0.0
    motor_coast_schedule: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    @classmethod
    def from_stages(cls, pressurize: StageResult, depressurize: StageResult) -> PlantModels:
        """Both identified stages (``identify_pressurize``/``identify_depressurize``,
        each with its input map) as the controllers' models."""
        if pressurize.input_map is None or depressurize.input_map is None:
            raise ValueError("the GPC needs both input maps: identify without linear_input")
        return cls(pressurize.model, pressurize.input_map, depressurize.model,
                   depressurize.input_map, pressurize.output_map,
                   *cls.measured(pressurize.coast, pressurize.sensor_zero),
                   motor_coast_schedule=cls.coast_schedule(pressurize.coast))

    @staticmethod
    def measured(coast: CoastGain | None,
                 zero: SensorZero | None) -> tuple[float | None, float, float]:
        """``motor_coast_gain``, ``sensor_zero_mpa`` and ``sensor_noise_mpa`` from what
        the pressurising stage measured (``None``, 0 and 0 where it did not)."""
        return (None if coast is None else coast.gain,
                0.0 if zero is None else zero.correction_mpa,
                0.0 if zero is None else zero.noise_mpa)

    @staticmethod
    def coast_schedule(coast: CoastGain | None
                       ) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """``motor_coast_schedule`` from the stage's coast gain (``None`` without one)."""
        if coast is None or not coast.schedule_end_mpa:
            return None
        return coast.schedule_end_mpa, coast.schedule_gain


@lru_cache(maxsize=8)
def identified_models(params: PlantParams, seed: int = 0) -> PlantModels:
    """The GPC's models for ``params``: the user's path, on the virtual bench (cached).

    Bench record (``run_bench``, the paper's experiment plan) -> identification
    of both stages -> model file (its text, as ``ehb identify DATA --out
    FILE.toml`` writes it) -> the models read back from that text. The file
    keeps every bit, so this is what ``--models`` on that file gives.
    """
    from ehb.ident.modelfile import models_toml, parse_models
    from ehb.sim.model_file import plant_models

    text = models_toml(virtual_bench_model_file(params, seed))
    return plant_models(parse_models(text, f"virtual bench model file (seed {seed})"))


def virtual_bench_model_file(params: PlantParams, seed: int = 0) -> ModelFile:
    """The model file ``ehb identify --bench --out FILE.toml`` writes for ``params``: the
    virtual bench's record (seed ``seed``), both stages identified, its provenance."""
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.modelfile import dataset_sha256, model_file_from_results, provenance_of

    ds = run_bench(params, BenchSettings(seed=seed))
    stages = [identify_pressurize(ds), identify_depressurize(ds)]
    prov = provenance_of(None, 1.0 / ds.dt_s, source=f"virtual bench (seed {seed})",
                         sha256=dataset_sha256(ds))
    return model_file_from_results(stages, prov)


def pid(params: PlantParams, dead_zone: bool = False) -> MotorValveController:
    """The baseline PID pair, optionally behind the eq-40 dead zone."""
    return MotorValveController(
        MotorPID(MOTOR_PID), ValvePI(VALVE_PI),
        DEAD_ZONE if dead_zone else NO_DEAD_ZONE,
        motor_map(params), valve_map(params), name="pid-dz" if dead_zone else "pid",
    )


def gpc(params: PlantParams, dead_zone: bool = False, self_tuning: bool = False,
        motor: GPCSettings | None = None, valve: GPCSettings | None = None,
        preview: Callable[[np.ndarray], np.ndarray] | None = None,
        prediction: PredictionSettings | None = None,
        coast_stop: bool | CoastSettings = False) -> MotorValveController:
    """The GPC pair on the models identified on ``params``, optionally self-tuning
    (``coast_stop``: with the coast stop, ``ehb.control.coast``, ``True`` or its
    settings)."""
    return gpc_from_models(identified_models(params), dead_zone, self_tuning, motor, valve,
                           preview, prediction, coast_stop)


def gpc_from_models(models: PlantModels, dead_zone: bool = False, self_tuning: bool = False,
                    motor: GPCSettings | None = None, valve: GPCSettings | None = None,
                    preview: Callable[[np.ndarray], np.ndarray] | None = None,
                    prediction: PredictionSettings | None = None,
                    coast_stop: bool | CoastSettings = False) -> MotorValveController:
    """The GPC pair on given models: those identified on any plant (``run_bench``
    with ``plant=``, or a real bench's record), optionally self-tuning.

    ``motor``/``valve`` override the channels' settings (default ``MOTOR_GPC``,
    ``VALVE_GPC``); ``preview`` gives both the future reference; ``prediction``
    predicts it from its own rate instead (``ehb.control.prediction``, no
    preview; the name gets ``+pred``; behind the dead zone the valve then latches as
    the motor does); a motor setting with the tracking mode (``track_ramp_steps``)
    needs it, and the name gets ``+track``. ``coast_stop`` (``True`` or its
    ``CoastSettings``) ends a step's rise early where the pressure on its way
    lands on the reference (``ehb.control.coast``; the models need their coast
    gain; the name gets ``+stop``, or ``+rise`` with ``full_rise``: the motor at full
    PWM until the stop).
    """
    if preview is not None and prediction is not None:
        raise ValueError("give the GPC either the future reference (preview) or its "
                         "prediction, not both")
    ms = motor if motor is not None else MOTOR_GPC
    vs = valve if valve is not None else VALVE_GPC
    if prediction is None and (ms.track_ramp_steps or vs.track_ramp_steps):
        raise ValueError("the GPC's tracking mode (track_ramp_steps > 0) plans from the "
                         "reference's rate, which only the prediction measures: --track "
                         "needs --predict; give it a prediction (or the controller file's "
                         "[prediction] table), or set track_ramp_steps = 0")
    if preview is not None:
        ms, vs = replace(ms, preview=True), replace(vs, preview=True)
    if self_tuning:
        if ms.preview:
            raise ValueError("the self-tuning GPC has no reference preview")
        motor_ch: GPC = SelfTuningGPC(models.motor_model, ms,
                                      output_map=models.motor_output_map)
    else:
        motor_ch = GPC(models.motor_model, ms, preview=preview,
                       output_map=models.motor_output_map)
    valve_ch = GPC(models.valve_model, vs, output="log", preview=preview)
    name = ("st" if self_tuning else "") + "gpc" + ("-dz" if dead_zone else "")
    if prediction is not None:
        name += "+pred"
    if ms.track_ramp_steps:
        name += "+track"
    stop = None
    if coast_stop is not False:
        stop = coast_stop_of(models, coast_stop if coast_stop is not True else None)
        name += "+rise" if stop.settings.full_rise else "+stop"
    sup = dead_zone_for(models) if dead_zone else NO_DEAD_ZONE
    if prediction is not None and dead_zone:
        # the lead starts the valve before the reference has stopped falling: latched
        # as the motor is, it stays open until the pressure meets the reference instead
        # of closing in the band and opening again (docs/model.md §25)
        sup = replace(sup, latch_valve=True)
    return MotorValveController(motor_ch, valve_ch, sup,
                                models.motor_map, models.valve_map, name=name,
                                motor_idle_at_dead_zone=True, prediction=prediction,
                                coast_stop=stop, sensor_zero_mpa=models.sensor_zero_mpa)


def coast_stop_of(models: PlantModels, settings: CoastSettings | None = None) -> CoastStop:
    """The coast stop (``ehb.control.coast``) on ``models``' pressurising stage."""
    if models.motor_coast_gain is None:
        raise ValueError("the models have no coast gain, which the coast stop needs: "
                         "identify a record with motor stops followed by a rest with valve 6 "
                         "closed (the bench plan's runs to 8 MPa have them)")
    return CoastStop(models.motor_model, models.motor_map, models.motor_coast_gain,
                     models.motor_output_map, settings, models.motor_coast_schedule)


CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "pid": lambda p, **kw: pid(p, dead_zone=False),
    "pid-dz": lambda p, **kw: pid(p, dead_zone=True),
    "gpc": lambda p, **kw: gpc(p, dead_zone=False, **kw),
    "gpc-dz": lambda p, **kw: gpc(p, dead_zone=True, **kw),
    "stgpc-dz": lambda p, **kw: gpc(p, dead_zone=True, self_tuning=True, **kw),
    "relay": lambda p, **kw: Relay(RelaySettings(dt_s=MOTOR_DT_S)),
    "pmpc": lambda p, **kw: _pmpc(p),
}


def _pmpc(params: PlantParams) -> Controller:
    """``pmpc``: physical-model predictive control with ``params`` as its model
    (``ehb.control.pmpc``; ``ehb simulate --physical FILE.toml`` gives it a fit)."""
    from ehb.control.pmpc import PhysicalMPC

    return PhysicalMPC(params)


def is_gpc(name: str) -> bool:
    """Whether controller ``name`` is a GPC pair (``gpc``, ``gpc-dz``, ``stgpc-dz``): the ones
    that run on identified models and take GPC settings."""
    return name.startswith(("gpc", "stgpc"))


def make_controller(name: str, params: PlantParams, dead_zone: bool = False,
                    motor_gpc: GPCSettings | None = None,
                    preview: Callable[[np.ndarray], np.ndarray] | None = None,
                    prediction: PredictionSettings | None = None,
                    coast_stop: bool | CoastSettings = False) -> Controller:
    """Build a controller by CLI name; ``dead_zone`` turns ``pid`` into ``pid-dz``.

    ``motor_gpc`` overrides the motor GPC's settings (``--np``, ``--nu``,
    ``--gamma``); ``preview`` gives GPCs the future reference; ``prediction``
    (``--predict``) has them predict it from its own rate; ``coast_stop``
    (``--coast-stop``, or its settings for ``--full-rise``) adds the coast stop
    (``ehb.control.coast``).
    """
    if dead_zone and not name.endswith("-dz"):
        name = f"{name}-dz"
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    if not is_gpc(name):
        if (motor_gpc is not None or preview is not None or prediction is not None
                or coast_stop is not False):
            raise ValueError(f"--np/--nu/--gamma/--preview/--predict/--coast-stop/--full-rise "
                             f"apply to "
                             f"the GPC controllers, not {name}")
        return CONTROLLERS[name](params)
    return CONTROLLERS[name](params, motor=motor_gpc, preview=preview, prediction=prediction,
                             coast_stop=coast_stop)
