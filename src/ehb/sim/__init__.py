"""The closed loop, maneuvers, metrics and the controller registry."""

from ehb.results import SimResult
from ehb.sim.limits import time_optimal_t90
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import MANEUVERS, Maneuver, make_maneuver
from ehb.sim.metrics import Metrics, compute_metrics

__all__ = ["MANEUVERS", "Maneuver", "Metrics", "SimResult", "compute_metrics",
           "make_maneuver", "simulate", "time_optimal_t90"]
