"""The unit's own monitoring of its pressure sensor and valve driver, tick by tick.

The hydraulic unit sees every sample of its sensor and drives its valve every
tick; the controller sees one reading per control period, over the bus. These
checks run at the unit (the bench's ``ehb.rcp.nodes.UnitNode``, and
``ehb.faults.FaultyPlant``, which plays the unit in simulation); their counts
go to the controller side's supervisor (``ehb.faults.Supervisor``), on the
bench in the ``UnitSupply`` frame.
"""

from __future__ import annotations

import math

from ehb.params import PlantParams


class SampleRepeats:
    """The unit's count of pressure samples in a row that repeat the one before.

    The unit sees every sample of its sensor (1 kHz here), the controller one per
    control period. A frozen or lost sensor repeats its last value; a healthy noisy
    one repeats a sample with probability ``p1`` (``MonitorSettings.derive``), so the
    count ``n`` has probability ``p1^n``. ``update`` takes the reading of each unit
    tick; ticks between the sensor's own samples (a sensor slower than the tick
    holds its value) are not counted. A reading that is not finite resets the count.
    """

    def __init__(self, ticks_per_sample: int = 1) -> None:
        if ticks_per_sample < 1:
            raise ValueError(f"ticks_per_sample must be >= 1, got {ticks_per_sample!r}")
        self.every = int(ticks_per_sample)
        self.reset()

    def reset(self) -> None:
        """No sample seen."""
        self.count = 0
        self._k = 0
        self._last = math.nan

    def update(self, reading: float) -> int:
        """One unit tick's reading; the count after it."""
        if self._k % self.every == 0:
            if math.isfinite(reading) and reading == self._last:
                self.count += 1
            else:
                self.count = 0
            self._last = reading
        self._k += 1
        return self.count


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
    """

    def __init__(self, carrier_ticks: int) -> None:
        if carrier_ticks < 1:
            raise ValueError(f"carrier_ticks must be >= 1, got {carrier_ticks!r}")
        self.carrier_ticks = int(carrier_ticks)
        self.reset()

    def reset(self) -> None:
        """No tick seen, no disagreement."""
        self.count = 0
        self._dark = 0          # ticks commanded on in a row without the coil on

    def update(self, commanded: float, drive: float) -> int:
        """One tick's command (valve duty) and the driver's feedback; the count after it."""
        if not math.isfinite(drive):
            self._dark = 0
            return self.count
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

    @classmethod
    def of(cls, params: PlantParams) -> ValveDriveCheck:
        """For the unit's valve carrier (``valve.pwm_frequency_hz``) and tick."""
        return cls(max(1, round(1.0 / (params.valve.pwm_frequency_hz
                                       * params.solver.plant_dt_s))))
