"""The physical EHB plant: motor-pump, lines, wheel cylinders, valve 6, sensors.

``Plant`` advances the nonlinear model (eqs 1-8) into a ``PlantTrace``;
``SensedPlant`` puts it and its pressure sensor behind the plug-in contract
``PlantLike`` (``reset``/``step`` returning a ``PlantReading``) that every
driver of a plant accepts. The compiled kernel is internal to this package.
"""

from ehb.plant.contract import PlantLike, PlantReading, SensedPlant, as_reading
from ehb.plant.model import Plant
from ehb.plant.trace import PlantChunk, PlantTrace

__all__ = ["Plant", "PlantChunk", "PlantLike", "PlantReading", "PlantTrace", "SensedPlant",
           "as_reading"]
