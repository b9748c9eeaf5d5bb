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

from ehb.control.base import PedalInput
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

    def at(self, k: int) -> PedalInput:
        """The controller's pedal input at plant tick ``k`` (filtered travel, speed)."""
        return PedalInput(float(self.travel_mm[k]), float(self.speed_mm_s[k]))

    @property
    def pedal_start_s(self) -> float | None:
        """When the pedal starts to move (true travel changes), or None."""
        moving = np.flatnonzero(np.abs(np.diff(self.travel_true_mm)) > 1e-9)
        return float(self.t[moving[0]]) if moving.size else None


class PedalChain:
    """The chain after the angle sensor, one sample at a time (Figure 17).

    ``step(angle_deg)`` takes one pedal-angle reading (the sensor's, at its
    rate ``dt_s``) and returns the controller's pedal input (the filter's
    travel and speed) and the reference pressure:

        eq 21 -> Levant differentiator (eq 23) or Kalman filter -> play -> eq 22

    ``ehb simulate`` runs it over a whole run (``pedal_chain``) and the bench's
    controller node steps it on the angle of each status frame, so both derive
    the reference the same way. ``play_mm`` defaults to half the sensor's travel
    resolution (0: the paper's chain).
    """

    def __init__(self, sensor: SensorParams, dt_s: float, filt: str = "levant",
                 pedal_map: GaussianMap | TableMap | None = None,
                 levant: LevantSettings | None = None, play_mm: float | None = None) -> None:
        self.lever_mm = sensor.pedal_lever_mm
        self.filter: LevantDifferentiator | KalmanFilter2
        if filt == "levant":
            self.filter = LevantDifferentiator(levant if levant is not None
                                               else LevantSettings(dt_s=dt_s))
        elif filt == "kalman":
            r = sensor.pedal_resolution_mm ** 2 / 12 + sensor.pedal_noise_mm ** 2
            self.filter = KalmanFilter2(dt_s, q=2e4, r=r)
        else:
            raise ValueError(f"unknown pedal filter {filt!r}; use 'levant' or 'kalman'")
        self.map = pedal_map if pedal_map is not None else GaussianMap()
        self.play_mm = 0.5 * sensor.pedal_resolution_mm if play_mm is None else play_mm
        if not self.play_mm >= 0.0:
            raise ValueError(f"pedal play_mm must be >= 0, got {play_mm!r}")
        self.reset()

    def reset(self) -> None:
        self.filter.reset()
        self._held: float | None = None

    def step(self, angle_deg: float) -> tuple[PedalInput, float]:
        """One angle reading in; the filtered pedal and the reference (MPa) out."""
        travel = float(travel_from_angle(angle_deg, self.lever_mm))       # eq 21
        x, v = self.filter.step(travel)                                   # eq 23
        # play (backlash): the held travel moves only when pulled past the width
        w = self.play_mm
        if self._held is None:
            self._held = x
        elif x > self._held + w:
            self._held = x - w
        elif x < self._held - w:
            self._held = x + w
        return PedalInput(x, v), self.map.scalar(self._held)              # eq 22


def pedal_angle_sensor(sensor: SensorParams, plant_dt_s: float, seed: int = 0
                       ) -> PedalAngleSensor:
    """The pedal-angle sensor of a run with noise seed ``seed`` (simulation and bench)."""
    return PedalAngleSensor(sensor, plant_dt_s, np.random.default_rng(seed + 1000))


def pedal_chain(profile: PedalProfile, t: np.ndarray, sensor: SensorParams, plant_dt_s: float,
                seed: int = 0, filt: str = "levant",
                pedal_map: GaussianMap | TableMap | None = None,
                levant: LevantSettings | None = None,
                play_mm: float | None = None) -> PedalSignals:
    """Run the driver, the angle sensor and :class:`PedalChain` over plant ticks ``t``.

    ``t`` is uniform from 0; the chain steps at the sensor's rate and its
    outputs are held between samples.
    """
    travel = profile.travel(t)
    sens = pedal_angle_sensor(sensor, plant_dt_s, seed)
    angle = sens.measure_travel(travel)
    every = sens.every
    chain = PedalChain(sensor, every * plant_dt_s, filt, pedal_map, levant, play_mm)
    out = [chain.step(float(a)) for a in angle[::every]]
    x = np.repeat([p.travel_mm for p, _ in out], every)[:t.size]
    v = np.repeat([p.speed_mm_s for p, _ in out], every)[:t.size]
    ref = np.repeat([r for _, r in out], every)[:t.size]
    raw = travel_from_angle(angle, sensor.pedal_lever_mm)
    return PedalSignals(t, travel, profile.speed(t), raw, x, v, ref)
