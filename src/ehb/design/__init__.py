"""``ehb design``: the GPC pair tuned for a model file (docs/design.md).

:func:`design` searches both channels' settings by closed-loop simulation of
the identified models (:class:`ModelPlant`) over a stated uncertainty set and
maneuver set; :func:`write_design`/:func:`load_design` keep the result as a
controller file.
"""

from ehb.design.file import (
    ControllerDesign,
    DesignFileError,
    check_pair,
    design_of,
    load_design,
    write_design,
)
from ehb.design.search import (
    DESIGN_MANEUVERS,
    MOTOR_GRID,
    VALVE_GRID,
    Candidate,
    DesignResult,
    design,
)
from ehb.design.surrogate import ModelPlant
from ehb.design.uncertainty import UNCERTAINTY, Perturbation, perturb

__all__ = ["DESIGN_MANEUVERS", "MOTOR_GRID", "UNCERTAINTY", "VALVE_GRID", "Candidate",
           "ControllerDesign", "DesignFileError", "DesignResult", "ModelPlant", "Perturbation",
           "check_pair", "design", "design_of", "load_design", "perturb", "write_design"]
