"""Sensors: wheel pressure and pedal angle, with noise, quantisation and offset.

Each sensor is a small stateful object. ``sample`` gives the reading at one
plant tick (what a controller sees); ``measure`` converts a whole run of true
values at once. The sample is held between sample instants, so a slower sensor
rate shows as steps.
"""

from __future__ import annotations

import math

import numpy as np

from ehb.params import SensorParams
from ehb.ticks import whole_multiple


def _ticks_per_sample(rate_hz: float, plant_dt_s: float, name: str) -> int:
    return whole_multiple(1.0 / rate_hz, plant_dt_s, f"{name} period (it must divide the "
                          f"plant rate {1 / plant_dt_s:g} Hz)")


class _SampledSensor:
    """Sample-and-hold with Gaussian noise, offset, quantisation and clipping.

    The noise of tick ``k`` is the ``k``-th draw of the sensor's generator, so a
    loop that reads single ticks (``sample``) and a bulk conversion of the whole
    run afterwards (``measure``) give the same numbers.
    """

    def __init__(self, every: int, noise: float, resolution: float, offset: float,
                 lo: float, hi: float, rng: np.random.Generator) -> None:
        self.every = every
        self.noise = noise
        self.resolution = resolution
        self.offset = offset
        self.lo = lo
        self.hi = hi
        self._seed_state = rng.bit_generator.state
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence and forget the held sample."""
        self.rng.bit_generator.state = self._seed_state
        self._w = np.zeros(0)
        self._held = math.nan

    def _noise(self, k_end: int) -> np.ndarray:
        while self._w.shape[0] < k_end:
            more = self.rng.standard_normal(max(4096, self._w.shape[0]))
            self._w = np.concatenate([self._w, more])
        return self._w

    def noise_sequence(self, n_ticks: int) -> np.ndarray:
        """The standard-normal draws of ticks ``0..n_ticks-1`` (a copy): the noise
        ``sample`` and ``measure`` use, for a compiled loop that samples itself."""
        return self._noise(n_ticks)[:n_ticks].copy()

    def _convert(self, true: np.ndarray | float, w: np.ndarray | float) -> np.ndarray:
        v = np.asarray(true) + self.offset + self.noise * np.asarray(w)
        if self.resolution > 0.0:
            v = np.round(v / self.resolution) * self.resolution
        return np.clip(v, self.lo, self.hi)

    def sample(self, true_value: float, k: int) -> float:
        """The measured value at plant tick ``k`` (held between sample ticks).

        Scalar arithmetic, the same as ``_convert`` (both round half to even).
        """
        if k % self.every == 0:
            w = self._w if k < self._w.shape[0] else self._noise(k + 1)
            v = true_value + self.offset + self.noise * float(w[k])
            if self.resolution > 0.0:
                v = round(v / self.resolution) * self.resolution
            self._held = min(max(v, self.lo), self.hi)
        return self._held

    def measure(self, true: np.ndarray) -> np.ndarray:
        """Measured values for ticks 0..n-1 of a whole run of true values."""
        true = np.asarray(true, dtype=float)
        n = true.shape[0]
        idx = np.arange(0, n, self.every)
        vals = self._convert(true[idx], self._noise(n)[idx])
        return np.repeat(vals, self.every)[:n]


class PressureSensor(_SampledSensor):
    """Wheel-cylinder pressure sensor, MPa in, MPa out."""

    def __init__(self, params: SensorParams, plant_dt_s: float,
                 rng: np.random.Generator | None = None) -> None:
        super().__init__(
            every=_ticks_per_sample(params.pressure_rate_hz, plant_dt_s, "pressure sensor"),
            noise=params.pressure_noise_mpa,
            resolution=params.pressure_resolution_mpa,
            offset=params.pressure_offset_mpa,
            lo=0.0, hi=params.pressure_range_mpa,
            rng=rng if rng is not None else np.random.default_rng(0),
        )


class PedalAngleSensor(_SampledSensor):
    """Pedal angle sensor: travel in mm in, angle in degrees out (eq 21 inverted).

    The resolution is stated in travel (0.1 mm) as the paper does and converted
    to degrees with ``travel = pi*lp*angle/180``.
    """

    def __init__(self, params: SensorParams, plant_dt_s: float,
                 rng: np.random.Generator | None = None) -> None:
        self.deg_per_mm = 180.0 / (math.pi * params.pedal_lever_mm)
        super().__init__(
            every=_ticks_per_sample(params.pedal_rate_hz, plant_dt_s, "pedal sensor"),
            noise=params.pedal_noise_mm * self.deg_per_mm,
            resolution=params.pedal_resolution_mm * self.deg_per_mm,
            offset=0.0, lo=0.0, hi=90.0,
            rng=rng if rng is not None else np.random.default_rng(1),
        )

    def measure_travel(self, travel_mm: np.ndarray) -> np.ndarray:
        """Measured angle (deg) for a whole run of true travel (mm)."""
        return self.measure(np.asarray(travel_mm, dtype=float) * self.deg_per_mm)
