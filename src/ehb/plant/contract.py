"""The plant contract: what any plant must offer to be simulated, identified or benched.

A plant is a small stateful object stepped once per plant tick:

    plant.reset(pressure_mpa)                   # at rest, settled at this pressure
    reading = plant.step(motor_pwm, valve_pwm)  # one tick of dt_s at these duties

What a plant receives:

* ``dt_s`` (attribute): the plant tick in s. It is read once, when a loop is
  built; the controller's period must be a whole multiple of it.
* ``reset(pressure_mpa=0.0)``: back to rest, as at power-up: motor stopped
  (no current), valve closed, wheel pressure settled at ``pressure_mpa`` (MPa,
  >= 0). Called before every run, also before the first; a seeded sensor
  restarts its noise sequence, so two runs from the same reset read the same.
* ``step(motor_pwm, valve_pwm)``: both duties are floats in [0, 1] (motor PWM
  ``um``, valve-6 PWM ``uv``), held for exactly one tick of ``dt_s``. Drivers
  never command both actuators at once, but a plant need not rely on it.

What a plant returns, from ``step``, for the end of that tick:

* the *measured* wheel pressure in MPa as a ``float`` (what its sensor reads:
  noise, quantisation, offset, sample-and-hold are the plant's own business), or
* a :class:`PlantReading` when it knows more: the measured pressure, the true
  pressure (MPa), the motor current (A, the tick's mean), the supply voltage
  of the actuators (V, as the unit measures it) and the share of the tick valve
  6's driver had its coil on; any may be ``nan`` when unknown.

The reading is what a controller sees: ehb adds no sensor model to a user's
plant. Nothing else is asked: no parameters, no state, no other methods.
``ehb.sim.simulate(..., plant=obj)``, the virtual identification bench
``ehb.ident.bench.run_bench(plant=obj)`` and the bench's unit node
``ehb.rcp.nodes.UnitNode(..., plant=obj)`` all take such an object.
:class:`SensedPlant` is the library's own plant with its pressure sensor behind
the same contract.

Examples
--------
A plant written from scratch, a first-order lag from motor PWM to pressure:

>>> class Lag:
...     dt_s = 1e-3
...     def reset(self, pressure_mpa: float = 0.0) -> None:
...         self.p = pressure_mpa
...     def step(self, motor_pwm: float, valve_pwm: float) -> float:
...         self.p += self.dt_s / 0.1 * (20.0 * motor_pwm - self.p) - 5e-3 * valve_pwm * self.p
...         return self.p
>>> isinstance(Lag(), PlantLike)
True
>>> r = as_reading(3.0)
>>> r.pressure_mpa, r.motor_current_a, r.valve_drive
(3.0, nan, nan)
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ehb.params import PlantParams
from ehb.plant.layout import Output
from ehb.plant.model import Plant
from ehb.plant.sensors import PressureSensor
from ehb.plant.trace import PlantTrace

#: the trace columns ``SensedPlant.step`` reads, as plain indices (a tick's hot path)
_IM, _PVAL = int(Output.IM), int(Output.PVAL)


class PlantReading(NamedTuple):
    """One tick's reading: measured pressure (MPa), and what else the plant knows.

    ``pressure_true_mpa`` (MPa), ``motor_current_a`` (A, tick mean),
    ``supply_v`` (the actuators' supply voltage, V) and ``valve_drive`` (the share
    of the tick, 0 to 1, for which valve 6's driver switched its coil on: the
    output stage's feedback for this tick's command, not the command) are
    ``nan`` when the plant does not know them. The unit checks ``valve_drive``
    against its commands only on the library's plant, whose valve carrier it
    knows (``ehb.rcp.unit_checks``).
    """

    pressure_mpa: float
    pressure_true_mpa: float = math.nan
    motor_current_a: float = math.nan
    supply_v: float = math.nan
    valve_drive: float = math.nan


@runtime_checkable
class PlantLike(Protocol):
    """A plant: ``dt_s``, ``reset(pressure_mpa)``, ``step(motor_pwm, valve_pwm)`` (module notes)."""

    dt_s: float

    def reset(self, pressure_mpa: float = 0.0) -> None:
        """Back to rest: motor stopped, valve closed, pressure at ``pressure_mpa`` (MPa)."""

    def step(self, motor_pwm: float, valve_pwm: float) -> float | PlantReading:
        """One tick at these duties; the measured pressure (MPa) after it."""
        ...


def as_reading(value: float | PlantReading) -> PlantReading:
    """A plant's ``step`` result as a :class:`PlantReading` (a float is the measured pressure)."""
    if isinstance(value, PlantReading):
        return value
    return PlantReading(float(value))


class SensedPlant:
    """The library's plant and its pressure sensor behind the plant contract.

    ``step`` advances the :class:`~ehb.plant.model.Plant` one tick, counts it
    (``k``, zero after ``reset``) and reads the
    :class:`~ehb.plant.sensors.PressureSensor` at tick ``k``: the noise of tick
    ``k`` is the ``k``-th draw of its generator seeded with ``seed``, as in
    ``ehb.sim.simulate`` with the same seed.

    Parameters
    ----------
    params : PlantParams, optional
        Plant and sensor parameters (default: the calibrated passenger car).
    seed : int
        Seed of the sensor noise.
    compiled : bool
        Use the numba-compiled kernel (default) or the same code as plain Python.

    Examples
    --------
    >>> plant = SensedPlant(seed=1)
    >>> plant.reset(2.0)
    >>> r = plant.step(0.0, 0.0)
    >>> round(r.pressure_true_mpa, 3), abs(r.pressure_mpa - 2.0) < 0.1, r.motor_current_a
    (2.0, True, 0.0)
    >>> r.supply_v
    12.0
    """

    def __init__(self, params: PlantParams | None = None, seed: int = 0,
                 compiled: bool = True) -> None:
        self.plant = Plant(params, compiled=compiled)
        self.params = self.plant.params
        self.dt_s = self.plant.dt_s
        self.sensor = PressureSensor(self.params.sensor, self.dt_s, np.random.default_rng(seed))
        self._tick = PlantTrace(1)
        self.k = 0
        self.reset()

    def reset(self, pressure_mpa: float = 0.0) -> None:
        """Plant at rest at ``pressure_mpa``; tick count and sensor noise restart."""
        self.plant.reset(pressure_mpa)
        self.sensor.reset()
        self.k = 0
        self.sensor.sample(self.plant.pressure_mpa, 0)   # the held sample of tick 0

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
        """One tick: the sensor's reading, the true pressure, the motor current, the
        supply, and the share of the tick valve 6's coil was switched on."""
        self.plant.advance_into(motor_pwm, valve_pwm, 1, self._tick, 0)
        self.k += 1
        y = self.plant.pressure_mpa
        row = self._tick._raw[0]               # this tick's outputs (no column copies)
        params = self.plant.params
        supply = params.motor.supply_voltage_v
        coil_w = supply * params.valve.coil_current_a
        drive = min(float(row[_PVAL]) / coil_w, 1.0) if coil_w > 0.0 else math.nan
        return PlantReading(self.sensor.sample(y, self.k), y, float(row[_IM]), supply, drive)
