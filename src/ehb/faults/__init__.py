"""Faults: injected into the plant, found by a supervisor, answered by the hydraulic fallback.

* :mod:`ehb.faults.spec`: fault kinds and the ``KIND@T_S[:ARG]`` parser;
* :mod:`ehb.faults.plant`: :class:`FaultyPlant`, any plant with faults (plant contract);
* :mod:`ehb.faults.monitor`: :class:`Supervisor`, detectors and reaction (controller contract);
* :mod:`ehb.faults.thresholds`: :class:`MonitorSettings` (the detectors' thresholds) and the
  motor data of its current model;
* :mod:`ehb.faults.fallback`: the master cylinder that brakes when the unit gives up;
* :mod:`ehb.faults.matrix`: every fault kind on the matrix's maneuvers (``ehb faults``).

See docs/faults.md.
"""

from ehb.faults.fallback import MasterCylinder
from ehb.faults.monitor import MonitorSettings, Supervisor
from ehb.faults.plant import FaultyPlant
from ehb.faults.spec import KINDS, Fault, parse_fault

__all__ = ["KINDS", "Fault", "FaultyPlant", "MasterCylinder", "MonitorSettings", "Supervisor",
           "parse_fault"]
