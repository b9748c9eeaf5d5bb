"""The physical EHB plant: motor-pump, lines, wheel cylinders, valve 6, sensors."""

from ehb.plant.model import Plant, PlantChunk

__all__ = ["Plant", "PlantChunk"]
