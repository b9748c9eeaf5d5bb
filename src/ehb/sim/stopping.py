"""A closed-loop run's wheel pressure applied to the car (``ehb.vehicle``).

The brake onset is the driver's first pedal movement on pedal maneuvers and the
first non-zero reference otherwise; the pressure is the plant's true wheel
pressure, held at its last value after the run (the driver keeps the pedal).
"""

from __future__ import annotations

import numpy as np

from ehb.results import SimResult
from ehb.vehicle import VehicleParams, VehicleRun, simulate_stop, stopping_metrics

#: the initial speed of ``ehb simulate --vehicle`` and the report's stopping figure
DEFAULT_SPEED_KM_H = 100.0


def brake_onset_s(result: SimResult) -> float:
    """When braking starts: the pedal's first movement, or the first reference above 0."""
    if result.pedal is not None and result.pedal.pedal_start_s is not None:
        return result.pedal.pedal_start_s
    on = np.flatnonzero(result.pressure_ref > 0.0)
    return float(result.t[on[0]]) if on.size else float(result.t[0])


def stop_run(result: SimResult, vehicle: VehicleParams | None = None,
             speed_km_h: float = DEFAULT_SPEED_KM_H) -> VehicleRun:
    """The car braked by ``result``'s wheel pressure from ``speed_km_h``."""
    return simulate_stop(result.t, result.pressure, speed_km_h / 3.6, vehicle)


def vehicle_metrics(result: SimResult, vehicle: VehicleParams | None = None,
                    speed_km_h: float = DEFAULT_SPEED_KM_H) -> dict[str, object]:
    """The keys ``ehb simulate --vehicle --json`` adds (``ehb.vehicle.stopping_metrics``)."""
    veh = vehicle if vehicle is not None else VehicleParams()
    onset = brake_onset_s(result)
    out: dict[str, object] = {"vehicle_speed_km_h": speed_km_h, "road": veh.road,
                              "brake_onset_s": onset}
    out.update(stopping_metrics(stop_run(result, veh, speed_km_h), onset))
    return out
