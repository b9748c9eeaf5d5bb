"""The physical EHB plant: motor-pump, lines, wheel cylinders, valve 6, sensors.

``Plant`` advances the nonlinear model (eqs 1-8) into a ``PlantTrace``;
``SensedPlant`` puts it and its pressure sensor behind the plug-in contract
``PlantLike`` (``reset``/``step`` returning a ``PlantReading``) that every
driver of a plant accepts. The compiled kernel is internal to this package;
``motor_step``, its motor equation for one step (eq 1, scalars in and out), and
``motor_constants``, what that step needs worked out once for a voltage and a
step length, are public, so that a model of the motor elsewhere (the fault
supervisor's current model) steps the same equation.
"""

from ehb.plant.contract import PlantLike, PlantReading, SensedPlant, as_reading
from ehb.plant.kernel import motor as motor_step
from ehb.plant.kernel import motor_constants
from ehb.plant.model import Plant
from ehb.plant.trace import PlantChunk, PlantTrace

__all__ = ["Plant", "PlantChunk", "PlantLike", "PlantReading", "PlantTrace", "SensedPlant",
           "as_reading", "motor_constants", "motor_step"]
