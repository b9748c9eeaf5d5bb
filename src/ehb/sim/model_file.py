"""Controllers built on a model file (``ehb identify DATA --out FILE.toml``).

The GPC pair of ``gpc``, ``gpc-dz`` and ``stgpc-dz`` needs both stages and
both input maps (docs/model.md §14); here they come from a file written by
:func:`ehb.ident.modelfile.write_models` instead of an identification of the
built-in plant. A file identified on a plant's bench record gives the same
models, to the bit, as :func:`ehb.sim.controllers.identified_models` on that
plant, so the controller and every number it produces are the same too.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ehb.control.coast import CoastSettings
from ehb.control.gpc import GPCSettings
from ehb.control.prediction import PredictionSettings
from ehb.control.split import MotorValveController
from ehb.ident.modelfile import ModelFile, load_models
from ehb.sim.controllers import PlantModels, gpc_from_models

#: controller names that run on identified models, and what they are
MODEL_CONTROLLERS = {"gpc": (False, False), "gpc-dz": (True, False),
                     "stgpc-dz": (True, True)}          # name -> (dead zone, self-tuning)
#: the controller ``--models`` builds when none is named
DEFAULT_MODEL_CONTROLLER = "gpc-dz"


def plant_models(mf: ModelFile, path: str | Path = "model file") -> PlantModels:
    """Both stages of a loaded model file as the controllers' models.

    Raises
    ------
    ValueError
        If a stage or an input map is missing, naming which and how to get it.
    """
    found = {}
    for stage, what in (("pressurize", "motor steps with valve 6 closed"),
                        ("depressurize", "valve steps with the motor off")):
        sm = mf.stages.get(stage)
        if sm is None:
            raise ValueError(f"{path}: has no [{stage}] stage; the GPC pair needs both: "
                             f"identify a record that holds {what} as well")
        if sm.input_map is None:
            raise ValueError(f"{path}: [{stage}] has no input_map (identified with "
                             "--linear-input); the GPC needs the map: identify without it")
        found[stage] = (sm.model, sm.input_map)
    (pm, pmap), (dm, dmap) = found["pressurize"], found["depressurize"]
    press = mf.stages["pressurize"]
    return PlantModels(pm, pmap, dm, dmap, press.output_map,
                       *PlantModels.measured(press.coast, press.sensor_zero),
                       motor_coast_schedule=PlantModels.coast_schedule(press.coast))


def load_plant_models(path: str | Path) -> PlantModels:
    """Read a model file and return its two stages for the GPC (``ValueError`` if unusable)."""
    return plant_models(load_models(path), path)


def controller_from_models(name: str, models: PlantModels, dead_zone: bool = False,
                           motor_gpc: GPCSettings | None = None,
                           preview: Callable[[np.ndarray], np.ndarray] | None = None,
                           valve_gpc: GPCSettings | None = None,
                           prediction: PredictionSettings | None = None,
                           coast_stop: bool | CoastSettings = False) -> MotorValveController:
    """The named GPC controller on ``models``; ``dead_zone`` turns ``gpc`` into ``gpc-dz``.

    The settings are those :func:`ehb.sim.controllers.make_controller` uses
    (``motor_gpc`` overrides the motor channel's, ``--np/--nu/--gamma`` or a
    controller file's; ``valve_gpc`` the valve channel's, a controller file's;
    ``coast_stop`` adds the coast stop, which needs the file's ``[pressurize.coast]``).
    """
    if dead_zone and not name.endswith("-dz"):
        name = f"{name}-dz"
    if name not in MODEL_CONTROLLERS:
        raise ValueError(f"--models builds a GPC controller: {', '.join(MODEL_CONTROLLERS)}; "
                         f"{name!r} does not use identified models")
    dz, st = MODEL_CONTROLLERS[name]
    return gpc_from_models(models, dead_zone=dz, self_tuning=st, motor=motor_gpc,
                           valve=valve_gpc, preview=preview, prediction=prediction,
                           coast_stop=coast_stop)
