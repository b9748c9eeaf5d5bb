"""The multi-rate closed loop: reference -> controller -> PWM -> plant -> sensor.

The plant steps every tick (1 kHz by default); the controller every
``controller.dt_s`` (a whole number of ticks, checked when the loop is built);
the sensor at its own rate. The controller sees only the reference, the
measured pressure and the pedal; the plant only the PWM commands.

Two ways to run the plant, the same schedule:

* the library's :class:`~ehb.plant.Plant` (the default): between controller
  steps the commands are held and the plant is advanced in one compiled call;
  the library's pressure sensor, seeded with ``seed``, gives the measurement;
* any other plant meeting :class:`~ehb.plant.PlantLike`: stepped tick by tick
  through the plant contract; its reading is the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehb.control.base import Controller, PwmCommand
from ehb.params import PlantParams
from ehb.pedal.chain import PedalSignals, pedal_chain
from ehb.plant import Plant, PlantLike, PlantTrace, as_reading
from ehb.plant.sensors import PressureSensor
from ehb.results import SimResult
from ehb.sim.maneuvers import Maneuver
from ehb.ticks import whole_multiple


def simulate(maneuver: Maneuver, controller: Controller, params: PlantParams | None = None,
             *, seed: int = 0, plant: Plant | PlantLike | None = None) -> SimResult:
    """Run ``controller`` on a plant through ``maneuver``.

    Parameters
    ----------
    maneuver : Maneuver
        Reference profile (or pedal profile), duration and initial pressure.
    controller : Controller
        Any object meeting :class:`ehb.control.base.Controller`.
    params : PlantParams, optional
        Parameters of the library plant and its sensors (default: the calibrated
        car). Ignored for the plant itself when ``plant`` is given; the pedal
        sensor of pedal maneuvers always comes from here.
    seed : int
        Seed of the sensor noise (pressure sensor of the library plant, pedal sensor).
    plant : Plant or PlantLike, optional
        ``None``: a library :class:`~ehb.plant.Plant` on ``params``. A library
        ``Plant`` (for example the uncompiled one) runs with the library's
        pressure sensor, seeded with ``seed``. Any other object meeting
        :class:`~ehb.plant.PlantLike` is reset to the maneuver's initial
        pressure and stepped once per tick through its ``step``; ehb adds no
        sensor: its reading is what the controller sees (at ``t = 0``, before
        the first tick, the pressure it was reset to).

    Returns
    -------
    SimResult
        For a library plant, every signal. For another plant: ``pressure`` is
        the true pressure where its reading reports one, else the measured
        one; ``pressure_measured`` its readings; ``motor_current`` the reported
        current, NaN where it reports none (0 at ``t = 0``, at rest after the
        reset, if it reports any); ``motor_speed``, the powers, the valve
        position and ``hydraulic_work_j`` are NaN (the contract does not carry them).
    """
    if plant is None or isinstance(plant, Plant):
        lib = plant if plant is not None else Plant(params)
        return _simulate_library(maneuver, controller, lib, seed)
    return _simulate_plant_like(maneuver, controller, plant,
                                params if params is not None else PlantParams(), seed)


@dataclass(frozen=True)
class _Schedule:
    """A run's tick grid: ``n`` plant ticks, the controller every ``n_ctrl``."""

    n: int
    n_ctrl: int
    t: np.ndarray
    ref: np.ndarray
    pedal: PedalSignals | None
    p0: float


def _schedule(maneuver: Maneuver, controller: Controller, dt: float, params: PlantParams,
              seed: int) -> _Schedule:
    n_ctrl = whole_multiple(controller.dt_s, dt, "controller period vs plant tick")
    n = round(maneuver.duration_s / dt)
    t = np.arange(n + 1) * dt
    pedal = None
    if maneuver.pedal is not None:                    # driver -> sensor -> filter -> eq 22
        pedal = pedal_chain(maneuver.pedal, t, params.sensor, dt, seed=seed)
        ref = pedal.reference_mpa
    else:
        ref = maneuver.reference(t)
    # a pedal maneuver starts settled at the pressure its first reading asks for
    p0 = float(ref[0]) if pedal is not None else maneuver.initial_pressure_mpa
    return _Schedule(n, n_ctrl, t, ref, pedal, p0)


def _simulate_library(maneuver: Maneuver, controller: Controller, plant: Plant,
                      seed: int) -> SimResult:
    """The library plant, advanced in whole controller periods, and its sensor."""
    dt = plant.dt_s
    s = _schedule(maneuver, controller, dt, plant.params, seed)
    n, n_ctrl, pedal = s.n, s.n_ctrl, s.pedal
    sensor = PressureSensor(plant.params.sensor, dt, np.random.default_rng(seed))
    plant.reset(s.p0)
    controller.reset()
    trace = PlantTrace(n + 1)
    plant.write_state(trace, 0)
    ref_list = s.ref.tolist()
    cmds: list[PwmCommand] = []
    for k in range(0, n, n_ctrl):
        y_meas = sensor.sample(plant.pressure_mpa, k)                  # sensor
        pedal_in = pedal.at(k) if pedal is not None else None          # pedal chain
        cmd = controller.step(k * dt, ref_list[k], y_meas, pedal_in)   # reference -> controller
        cmds.append(cmd)                                               # controller -> PWM
        plant.advance_into(cmd.motor_pwm, cmd.valve_pwm, min(n_ctrl, n - k), trace, k + 1)
    y = trace.pressure_mpa
    return _result(maneuver, controller, s, cmds, dt, pressure=y,
                   pressure_measured=sensor.measure(y), motor_speed=trace.motor_speed_rad_s,
                   motor_current=trace.motor_current_a, power_motor_w=trace.motor_power_w,
                   power_valve_w=trace.valve_power_w, valve_position=trace.valve_position,
                   hydraulic_work_j=plant.hydraulic_work_j)


def _simulate_plant_like(maneuver: Maneuver, controller: Controller, plant: PlantLike,
                         params: PlantParams, seed: int) -> SimResult:
    """Any plant meeting the contract, stepped tick by tick; its reading is the measurement."""
    dt = plant.dt_s
    s = _schedule(maneuver, controller, dt, params, seed)
    n, n_ctrl, pedal = s.n, s.n_ctrl, s.pedal
    measured = np.empty(n + 1)
    true = np.empty(n + 1)
    current = np.empty(n + 1)
    plant.reset(s.p0)
    controller.reset()
    measured[0] = true[0] = s.p0
    current[0] = 0.0                                                   # at rest after reset
    ref_list = s.ref.tolist()
    cmds: list[PwmCommand] = []
    for k in range(0, n, n_ctrl):
        pedal_in = pedal.at(k) if pedal is not None else None          # pedal chain
        cmd = controller.step(k * dt, ref_list[k], float(measured[k]), pedal_in)
        cmds.append(cmd)                                               # controller -> PWM
        for j in range(k + 1, min(k + n_ctrl, n) + 1):                 # PWM -> plant -> reading
            r = as_reading(plant.step(cmd.motor_pwm, cmd.valve_pwm))
            measured[j], true[j], current[j] = r[:3]
    if n > 0 and np.all(np.isnan(current[1:])):
        current[0] = math.nan                                          # reports no current
    nan = np.full(n + 1, math.nan)
    return _result(maneuver, controller, s, cmds, dt,
                   pressure=np.where(np.isnan(true), measured, true), pressure_measured=measured,
                   motor_speed=nan, motor_current=current, power_motor_w=nan.copy(),
                   power_valve_w=nan.copy(), valve_position=nan.copy(),
                   hydraulic_work_j=math.nan)


def _result(maneuver: Maneuver, controller: Controller, s: _Schedule, cmds: list[PwmCommand],
            dt: float, *, pressure: np.ndarray, pressure_measured: np.ndarray,
            motor_speed: np.ndarray, motor_current: np.ndarray, power_motor_w: np.ndarray,
            power_valve_w: np.ndarray, valve_position: np.ndarray,
            hydraulic_work_j: float) -> SimResult:
    """The run's record: commands held between controller ticks, the plant's signals."""
    n, n_ctrl = s.n, s.n_ctrl
    # commands held between controller ticks (the last one also at t[n])
    c = np.array(cmds, dtype=float).reshape(-1, 3)
    held = np.repeat(c[:, :2], n_ctrl, axis=0)[:n]
    held = np.vstack([held, held[-1:] if n else np.zeros((1, 2))])
    um, uv = held[:, 0].copy(), held[:, 1].copy()
    pedal = s.pedal
    return SimResult(
        t=s.t, pressure_ref=s.ref, pressure=pressure, pressure_measured=pressure_measured,
        motor_pwm=um, valve_pwm=uv, motor_speed=motor_speed, motor_current=motor_current,
        power_motor_w=power_motor_w, power_valve_w=power_valve_w, valve_position=valve_position,
        hydraulic_work_j=hydraulic_work_j, dt_s=dt, controller_dt_s=controller.dt_s,
        maneuver=maneuver.name, controller=controller.name, pedal=pedal,
        brake_assist=(np.concatenate([np.repeat(c[:, 2], n_ctrl)[:n], [0.0]])
                      if pedal is not None else None),
        ba_trigger_s=(float(np.flatnonzero(c[:, 2])[0] * n_ctrl * dt)
                      if pedal is not None and np.any(c[:, 2]) else None),
    )
