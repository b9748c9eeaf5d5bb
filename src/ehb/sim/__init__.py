"""The closed loop, maneuvers, metrics and the controller registry."""

from ehb.sim.loop import SimResult, simulate
from ehb.sim.maneuvers import MANEUVERS, Maneuver, make_maneuver
from ehb.sim.metrics import Metrics, compute_metrics

__all__ = ["MANEUVERS", "Maneuver", "Metrics", "SimResult", "compute_metrics",
           "make_maneuver", "simulate"]
