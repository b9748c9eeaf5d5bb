"""The pedal chain: driver -> angle sensor -> filter -> reference map (Figure 17).

It depends only on the driver, not on the plant, so a whole run is computed
before the closed loop starts, sample by sample as a controller would:

    travel (driver) -> angle sensor (100 Hz, 0.1 mm steps, noise) -> eq 21
    -> Levant differentiator (eq 23) or Kalman filter -> play -> eq 22 -> reference

The play (backlash) of half a sensor step between the filtered travel and the
map keeps a held pedal from flicking the reference between two quantisation
levels (the LD with lambda = 44 passes such single-step flicks almost
unfiltered), while following any real movement with at most that lag; the
brake assist uses the filter's own travel and speed (our addition; ``play_mm=0``
is the paper's chain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.params import SensorParams
from ehb.pedal.filters import KalmanFilter2, LevantDifferentiator, LevantSettings
from ehb.pedal.profiles import PedalProfile
from ehb.pedal.reference import GaussianMap, TableMap, travel_from_angle
from ehb.plant.sensors import PedalAngleSensor


@dataclass(frozen=True)
class PedalSignals:
    """Per plant tick: true travel and speed, measured, filtered, reference."""

    t: np.ndarray
    travel_true_mm: np.ndarray
    speed_true_mm_s: np.ndarray
    travel_raw_mm: np.ndarray
    travel_mm: np.ndarray
    speed_mm_s: np.ndarray
    reference_mpa: np.ndarray

    @property
    def pedal_start_s(self) -> float | None:
        """When the pedal starts to move (true travel changes), or None."""
        moving = np.flatnonzero(np.abs(np.diff(self.travel_true_mm)) > 1e-9)
        return float(self.t[moving[0]]) if moving.size else None


def pedal_chain(profile: PedalProfile, t: np.ndarray, sensor: SensorParams, plant_dt_s: float,
                seed: int = 0, filt: str = "levant",
                pedal_map: GaussianMap | TableMap | None = None,
                levant: LevantSettings | None = None,
                play_mm: float | None = None) -> PedalSignals:
    """Run the chain over plant ticks ``t`` (uniform, from 0).

    ``play_mm`` defaults to half the sensor's travel resolution.
    """
    travel = profile.travel(t)
    sens = PedalAngleSensor(sensor, plant_dt_s, np.random.default_rng(seed + 1000))
    raw = travel_from_angle(sens.measure_travel(travel), sensor.pedal_lever_mm)
    every = sens.every
    dt_f = every * plant_dt_s
    if filt == "levant":
        f: LevantDifferentiator | KalmanFilter2 = LevantDifferentiator(
            levant if levant is not None else LevantSettings(dt_s=dt_f))
    elif filt == "kalman":
        r = sensor.pedal_resolution_mm ** 2 / 12 + sensor.pedal_noise_mm ** 2
        f = KalmanFilter2(dt_f, q=2e4, r=r)
    else:
        raise ValueError(f"unknown pedal filter {filt!r}; use 'levant' or 'kalman'")
    samples = raw[::every]
    est = np.array([f.step(float(z)) for z in samples])
    x = np.repeat(est[:, 0], every)[:t.size]
    v = np.repeat(est[:, 1], every)[:t.size]
    m = pedal_map if pedal_map is not None else GaussianMap()
    play = 0.5 * sensor.pedal_resolution_mm if play_mm is None else play_mm
    held = np.repeat(_play(est[:, 0], play), every)[:t.size]
    return PedalSignals(t, travel, profile.speed(t), raw, x, v, np.asarray(m(held)))


def _play(x: np.ndarray, width: float) -> np.ndarray:
    """Backlash: the output moves only when the input pulls it by more than ``width``."""
    out = np.empty_like(x)
    y = float(x[0]) if x.size else 0.0
    for k, v in enumerate(x):
        if v > y + width:
            y = float(v) - width
        elif v < y - width:
            y = float(v) + width
        out[k] = y
    return out
