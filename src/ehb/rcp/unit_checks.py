"""The unit's own monitoring of its pressure sensor and valve driver, tick by tick.

The hydraulic unit sees every sample of its sensor and drives its valve every
tick; the controller sees one reading per control period, over the bus. These
checks run at the unit (the bench's ``ehb.rcp.nodes.UnitNode``, and
``ehb.faults.FaultyPlant``, which plays the unit in simulation); their counts
go to the controller side's supervisor (``ehb.faults.Supervisor``), on the
bench in the ``UnitSupply`` frame.

Both need to know the hardware they watch: the sensor's sample rate and noise,
the valve carrier's period, in unit ticks. The unit knows them for the
library's plant (``ehb.plant.SensedPlant``, or a wrapper that declares them as
``unit_params``, as ``FaultyPlant`` does around it): ``known_params`` finds its
parameter set. For any other plant they are not known, and the unit reports neither (the
checks then stay off): a plant's sample-and-hold and its valve driver are its
own business (``ehb.plant.contract``).
"""

from __future__ import annotations

import math
from typing import Any

from ehb.params import PlantParams
from ehb.plant.contract import SensedPlant

#: a repeat count above the floor: this many sensor noise sigmas (clipped readings at
#: 0 repeat on a healthy sensor, a reading above it does so with probability p1)
FLOOR_SIGMAS = 3.0


def known_params(plant: Any) -> PlantParams | None:
    """The parameters of the hardware the unit watches: a ``SensedPlant``'s, or what a
    wrapper declares as its ``unit_params`` (``ehb.faults.FaultyPlant`` around the
    library plant); None for any other plant."""
    if isinstance(plant, SensedPlant):
        return plant.params
    declared = getattr(plant, "unit_params", None)
    return declared if isinstance(declared, PlantParams) else None


def sensor_sigma_mpa(params: PlantParams) -> float:
    """The pressure reading's noise: Gaussian noise and the quantisation's ``res/sqrt(12)``."""
    s = params.sensor
    return math.hypot(s.pressure_noise_mpa, s.pressure_resolution_mpa / math.sqrt(12.0))


class SampleRepeats:
    """The unit's count of pressure samples in a row that repeat the one before.

    The unit sees every sample of its sensor (1 kHz here), the controller one per
    control period. A frozen or lost sensor repeats its last value; a healthy noisy
    one lands ``n + 1`` samples in a row in one quantisation step with a small
    probability (``MonitorSettings.derive`` sizes the supervisor's threshold on
    it). ``update`` takes the reading of each unit tick; ticks between the sensor's
    own samples (a sensor slower than the tick holds its value) are not counted.
    A reading at or below ``floor`` (where a healthy sensor clips at 0 and repeats)
    or not finite resets the count, so the count means the same at the unit and
    wherever it is read, whatever reading goes with it there.
    """

    def __init__(self, ticks_per_sample: int = 1, floor: float = -math.inf) -> None:
        if ticks_per_sample < 1:
            raise ValueError(f"ticks_per_sample must be >= 1, got {ticks_per_sample!r}")
        self.every = int(ticks_per_sample)
        self.floor = float(floor)
        self.reset()

    def reset(self) -> None:
        """No sample seen."""
        self.count = 0
        self._k = 0
        self._last = math.nan

    def update(self, reading: float) -> int:
        """One unit tick's reading; the count after it."""
        if self._k % self.every == 0:
            if math.isfinite(reading) and reading > self.floor and reading == self._last:
                self.count += 1
            else:
                self.count = 0
            self._last = reading
        self._k += 1
        return self.count

    @classmethod
    def of(cls, params: PlantParams, tick_s: float) -> SampleRepeats:
        """For the sensor of ``params`` on a unit ticking every ``tick_s``; the floor at
        ``FLOOR_SIGMAS`` of its noise."""
        every = max(1, round(1.0 / (params.sensor.pressure_rate_hz * tick_s)))
        return cls(every, FLOOR_SIGMAS * sensor_sigma_mpa(params))


class ValveDriveCheck:
    """The unit's own check of valve 6's driver: its output against its command.

    The unit commands the driver every tick and reads back whether it had the coil
    on (the output stage's feedback, ``PlantReading.valve_drive``). ``update`` counts
    the ticks at which the two disagree: the coil on while commanded off (a zero
    command switches it off at once), or still never on after ``carrier_ticks`` + 1
    ticks commanded on without a break (a duty latches at the next carrier start,
    docs/model.md §7, and switches the coil on from there). Done at the unit, tick
    by tick, the check does not depend on when a command crossed the bus. ``count``
    is the number of such ticks since ``reset``; a healthy driver never makes one.
    ``value`` is the count, or ``nan`` while no feedback has been seen.
    """

    def __init__(self, carrier_ticks: int) -> None:
        if carrier_ticks < 1:
            raise ValueError(f"carrier_ticks must be >= 1, got {carrier_ticks!r}")
        self.carrier_ticks = int(carrier_ticks)
        self.reset()

    def reset(self) -> None:
        """No tick seen, no disagreement."""
        self.count = 0
        self.known = False      # whether the driver's feedback has been seen
        self._dark = 0          # ticks commanded on in a row without the coil on

    def update(self, commanded: float, drive: float) -> int:
        """One tick's command (valve duty) and the driver's feedback; the count after it."""
        if not math.isfinite(drive):
            self._dark = 0
            return self.count
        self.known = True
        if commanded <= 0.0:
            self._dark = 0
            if drive > 0.0:
                self.count += 1                     # on while commanded off
        elif drive > 0.0:
            self._dark = 0
        else:
            self._dark += 1
            if self._dark > self.carrier_ticks:
                self.count += 1                     # never on through a carrier period
        return self.count

    @property
    def value(self) -> float:
        """The count, or ``nan`` while the driver's feedback is unknown."""
        return float(self.count) if self.known else math.nan

    @classmethod
    def of(cls, params: PlantParams, tick_s: float) -> ValveDriveCheck:
        """For the valve carrier of ``params`` (``valve.pwm_frequency_hz``) on a unit
        ticking every ``tick_s``."""
        return cls(max(1, round(1.0 / (params.valve.pwm_frequency_hz * tick_s))))


class UnitChecks:
    """Both of the unit's checks for the hardware behind ``plant``, on a unit ticking
    every ``tick_s``; both off (their counts ``nan``) where the unit does not know that
    hardware (``known_params`` is None). The bench's unit and ``FaultyPlant`` each run
    one, fed every tick with the reading, the valve duty the unit commanded and the
    driver's feedback."""

    def __init__(self, plant: Any, tick_s: float) -> None:
        self.params = known_params(plant)
        p = self.params
        self.repeats = None if p is None else SampleRepeats.of(p, tick_s)
        self.valve = None if p is None else ValveDriveCheck.of(p, tick_s)

    def reset(self) -> None:
        """No tick seen."""
        if self.repeats is not None:
            self.repeats.reset()
        if self.valve is not None:
            self.valve.reset()

    def update(self, reading: float, valve_commanded: float, valve_drive: float) -> None:
        """One unit tick: the pressure reading, the valve duty commanded, the feedback."""
        if self.repeats is not None:
            self.repeats.update(reading)
        if self.valve is not None:
            self.valve.update(valve_commanded, valve_drive)

    def repeats_count(self) -> float:
        """The count of repeated pressure samples; ``nan`` where the sensor is unknown."""
        return math.nan if self.repeats is None else float(self.repeats.count)

    def valve_faults(self) -> float:
        """The count of ticks valve 6's driver contradicted its command; ``nan`` where the
        carrier is unknown or no feedback has been seen."""
        return math.nan if self.valve is None else self.valve.value
