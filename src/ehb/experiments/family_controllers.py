"""The family benchmark's controllers: their names, and how each is built for a variant.

Ten controllers run every variant (``ehb.experiments.family``):

* ``gpc-dz (designed)``: ``ehb design``'s pair on the variant's identified
  models (``ehb.design.design(models).controller()``);
* ``gpc-dz+pred (designed)``: designed again with reference prediction
  (``ehb.control.prediction``, ``--predict``; no preview);
* ``gpc-dz+stop (designed)`` and ``gpc-dz+pred+stop (designed)``: those two
  pairs with the coast stop (``ehb.control.coast``), its coast gain identified
  on the variant's bench record (``ehb.ident.coast``);
* ``gpc-dz+pred+rise (designed)``: the predicting pair with the stop's
  full-power rise (``CoastSettings(full_rise=True)``, ``--full-rise``);
* ``gpc-dz+pred+track (designed)``: the predicting pair designed with the
  motor channel's tracking mode tried (``ehb design --predict --track``);
* ``pmpc (fitted)``: physical-model predictive control (``ehb.control.pmpc``)
  on the plant's physical parameters fitted to the variant's bench record
  (``ehb.ident.physical.fit_physical``);
* ``gpc-dz (shipped)``: ``gpc_from_models(identified_models(PlantParams()),
  dead_zone=True)``, designed on the nominal plant;
* ``pid-dz``: ``ehb.sim.controllers.pid(params, dead_zone=True)``;
* ``relay``: ``ehb.control.relay.Relay``, the full-power bound.

:func:`build_controllers` builds those a run asks for and records, per
controller, what failed; the others are built.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

from ehb.control.base import Controller
from ehb.control.relay import Relay
from ehb.params import PlantParams
from ehb.sim.controllers import PlantModels, gpc_from_models, identified_models, pid

if TYPE_CHECKING:
    from ehb.ident.data import Dataset

DESIGNED = "gpc-dz (designed)"
SHIPPED = "gpc-dz (shipped)"
#: the designed pair predicting the reference from its rate (``--predict``, no preview)
PREDICTING = "gpc-dz+pred (designed)"
#: the designed pair with the coast stop (``ehb.control.coast``)
STOPPING = "gpc-dz+stop (designed)"
#: the predicting pair with the coast stop: prediction for ramps and sines, the stop for steps
BOTH = "gpc-dz+pred+stop (designed)"
#: the predicting pair with the coast stop's full-power rise (``--full-rise``)
RISING = "gpc-dz+pred+rise (designed)"
#: the predicting pair designed with the tracking mode tried (``ehb design --predict --track``)
TRACKING = "gpc-dz+pred+track (designed)"
DESIGNS = (DESIGNED, PREDICTING, STOPPING, BOTH, RISING, TRACKING)
#: physical-model predictive control on the parameters fitted to the bench record
PHYSICAL = "pmpc (fitted)"
#: the controllers built from the variant's bench record
FROM_RECORD = (*DESIGNS, PHYSICAL)
CONTROLLERS = (*DESIGNS, PHYSICAL, SHIPPED, "pid-dz", "relay")


def error_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def designed_controller(models: PlantModels) -> Controller:
    """The GPC pair ``ehb design`` tunes on ``models`` (its best candidate)."""
    from ehb.design import design

    return design(models).controller()


def designed_controllers(models: PlantModels,
                         wanted: Sequence[str] = DESIGNS) -> dict[str, Controller | str]:
    """``ehb design``'s pairs on ``models`` that ``wanted`` names (of :data:`DESIGNS`):
    as designed, with reference prediction (designed again with it), each of the
    two with the coast stop, the predicting one with the stop's full-power
    rise, and the predicting one designed with the tracking mode tried. Each is
    built on its own: one that cannot be (no coast gain in the models, say) is
    its error text, the others are built."""
    from ehb.control.coast import CoastSettings
    from ehb.control.prediction import PredictionSettings
    from ehb.design import DesignResult, design

    out: dict[str, Controller | str] = {}
    # one search with and one without prediction, each run once (a failed one too); the
    # predicting one tries the tracking mode last if TRACKING is wanted, and the other
    # predicting pairs take its best candidate without it (the same search's others)
    track = TRACKING in wanted
    searches: dict[str, DesignResult | str] = {}
    for name in DESIGNS:
        if name not in wanted:
            continue
        predicting = name in (PREDICTING, BOTH, RISING, TRACKING)
        stop: bool | CoastSettings = (CoastSettings(full_rise=True) if name == RISING
                                      else name in (STOPPING, BOTH))
        key = "pred" if predicting else "plain"
        try:
            if key not in searches:
                searches[key] = design(models, prediction=PredictionSettings() if predicting
                                       else None, track=predicting and track)
        except Exception as exc:  # noqa: BLE001 - recorded, the other designs go on
            searches[key] = f"design failed: {error_text(exc)}"
        found = searches[key]
        if predicting and name != TRACKING and not isinstance(found, str):
            found = replace(found, ranked=tuple(c for c in found.ranked
                                                if not c.motor.track_ramp_steps))
        if isinstance(found, str):
            out[name] = found
            continue
        try:
            out[name] = found.controller(coast_stop=stop)
        except Exception as exc:  # noqa: BLE001 - this one only (no coast gain, say)
            out[name] = f"design failed: {error_text(exc)}"
    return out


def physical_controller(record: Dataset) -> Controller:
    """``pmpc (fitted)``: :class:`~ehb.control.pmpc.PhysicalMPC` on the physical
    parameters fitted to ``record`` (``ehb.ident.physical.fit_physical``)."""
    from ehb.control.pmpc import PhysicalMPC
    from ehb.ident.physical import fit_physical

    return PhysicalMPC(fit_physical(record).params, name=PHYSICAL)


def build_controllers(params: PlantParams, models: PlantModels | None, wanted: Sequence[str],
                      errors: dict[str, str],
                      record: Dataset | None = None) -> dict[str, Controller]:
    """The ``wanted`` controllers built for ``params``; a failure is recorded in ``errors``.

    ``record`` is the variant's bench record, which ``pmpc (fitted)`` is fitted to."""
    out: dict[str, Controller] = {}
    if any(name in wanted for name in DESIGNS) and models is not None:
        for name, built in designed_controllers(models, wanted).items():
            if isinstance(built, str):
                errors[name] = built
            else:
                out[name] = built
    if PHYSICAL in wanted and record is not None:
        try:
            out[PHYSICAL] = physical_controller(record)
        except Exception as exc:  # noqa: BLE001 - recorded, the others go on
            errors[PHYSICAL] = f"physical fit failed: {error_text(exc)}"
    if SHIPPED in wanted:
        try:
            out[SHIPPED] = gpc_from_models(identified_models(PlantParams()), dead_zone=True)
        except Exception as exc:  # noqa: BLE001
            errors[SHIPPED] = error_text(exc)
    if "pid-dz" in wanted:
        out["pid-dz"] = pid(params, dead_zone=True)
    if "relay" in wanted:
        out["relay"] = Relay()
    return out
