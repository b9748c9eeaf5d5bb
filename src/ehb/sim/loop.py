"""The multi-rate closed loop: reference -> controller -> PWM -> plant -> sensor.

The plant steps every tick (1 kHz by default); the controller every
``controller.dt_s`` (a whole number of ticks, checked when the loop is built);
the sensor at its own rate. Between controller steps the PWM commands are held
and the plant is advanced in one compiled call. The controller sees only the
reference and the sensor reading; the plant only the PWM commands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.control.base import Controller
from ehb.params import PlantParams
from ehb.pedal.chain import PedalSignals, pedal_chain
from ehb.plant import kernel as K
from ehb.plant.model import Plant
from ehb.plant.sensors import PressureSensor
from ehb.sim.maneuvers import Maneuver
from ehb.ticks import whole_multiple


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run, sampled at every plant tick (``t[k] = k*dt_s``).

    Pressures in MPa, PWM duties in [0, 1], speed rad/s, current A, power W.
    ``motor_pwm[k]``/``valve_pwm[k]`` are the commands applied from ``t[k]``.
    Pedal maneuvers add the pedal chain's signals, the brake-assist flag per
    tick and when it first fired.
    """

    t: np.ndarray
    pressure_ref: np.ndarray
    pressure: np.ndarray
    pressure_measured: np.ndarray
    motor_pwm: np.ndarray
    valve_pwm: np.ndarray
    motor_speed: np.ndarray
    motor_current: np.ndarray
    power_motor_w: np.ndarray
    power_valve_w: np.ndarray
    valve_position: np.ndarray
    hydraulic_work_j: float
    dt_s: float
    controller_dt_s: float
    maneuver: str
    controller: str
    pedal: PedalSignals | None = None
    brake_assist: np.ndarray | None = None
    ba_trigger_s: float | None = None

    @property
    def power_w(self) -> np.ndarray:
        """Total electrical power, motor and valve coil."""
        return self.power_motor_w + self.power_valve_w

    def to_columns(self) -> dict[str, np.ndarray]:
        """The time series as named columns (CSV header names with units)."""
        extra: dict[str, np.ndarray] = {}
        if self.pedal is not None:
            extra = {"pedal_travel_mm": self.pedal.travel_true_mm,
                     "pedal_travel_measured_mm": self.pedal.travel_raw_mm,
                     "pedal_travel_filtered_mm": self.pedal.travel_mm,
                     "pedal_speed_mm_s": self.pedal.speed_mm_s}
        if self.brake_assist is not None:
            extra["brake_assist"] = self.brake_assist
        base = {
            "t_s": self.t,
            "pressure_ref_mpa": self.pressure_ref,
            "pressure_mpa": self.pressure,
            "pressure_measured_mpa": self.pressure_measured,
            "motor_pwm": self.motor_pwm,
            "valve_pwm": self.valve_pwm,
            "motor_speed_rad_s": self.motor_speed,
            "motor_current_a": self.motor_current,
            "power_motor_w": self.power_motor_w,
            "power_valve_w": self.power_valve_w,
            "valve_position": self.valve_position,
        }
        return base | extra


def simulate(maneuver: Maneuver, controller: Controller, params: PlantParams | None = None,
             *, seed: int = 0, plant: Plant | None = None) -> SimResult:
    """Run ``controller`` on the plant through ``maneuver``.

    Parameters
    ----------
    maneuver : Maneuver
        Reference profile, duration and initial pressure.
    controller : Controller
        Any object with ``dt_s``, ``reset()`` and ``step(t, ref, measured)``.
    params : PlantParams, optional
        Plant parameters (ignored when ``plant`` is given).
    seed : int
        Seed of the sensor noise.
    plant : Plant, optional
        A plant object to use (for example the uncompiled one).
    """
    plant = plant if plant is not None else Plant(params)
    params = plant.params
    dt = plant.dt_s
    n_ctrl = whole_multiple(controller.dt_s, dt, "controller period vs plant tick")
    n = round(maneuver.duration_s / dt)
    t = np.arange(n + 1) * dt
    pedal = None
    if maneuver.pedal is not None:                    # driver -> sensor -> filter -> eq 22
        pedal = pedal_chain(maneuver.pedal, t, params.sensor, dt, seed=seed)
        ref = pedal.reference_mpa
    else:
        ref = maneuver.reference(t)
    sensor = PressureSensor(params.sensor, dt, np.random.default_rng(seed))
    update_pedal = getattr(controller, "update_pedal", None) if pedal is not None else None

    # a pedal maneuver starts settled at the pressure its first reading asks for
    p0 = float(ref[0]) if pedal is not None else maneuver.initial_pressure_mpa
    plant.reset(p0)
    controller.reset()
    raw = K.empty_outputs(n + 1)
    raw[0, K.O_Y] = raw[0, K.O_PH] = p0 * 1e6
    ref_list = ref.tolist()
    cmds = []
    ba = []
    for k in range(0, n, n_ctrl):
        y_meas = sensor.sample(raw[k, K.O_Y] * 1e-6, k)              # sensor
        if update_pedal is not None and pedal is not None:          # pedal -> brake assist
            update_pedal(float(pedal.travel_mm[k]), float(pedal.speed_mm_s[k]))
        cmd = controller.step(k * dt, ref_list[k], y_meas)            # reference -> controller
        if update_pedal is not None:
            ba.append(bool(getattr(controller, "active", False)))
        cmds.append(cmd)                                              # controller -> PWM
        plant.advance_into(cmd.motor_pwm, cmd.valve_pwm, min(n_ctrl, n - k), raw, k + 1)
    # commands held between controller ticks (the last one also at t[n])
    held = np.repeat(np.array(cmds, dtype=float).reshape(-1, 2), n_ctrl, axis=0)[:n]
    held = np.vstack([held, held[-1:] if n else np.zeros((1, 2))])
    um, uv = held[:, 0].copy(), held[:, 1].copy()
    y = raw[:, K.O_Y] * 1e-6
    return SimResult(
        t=t, pressure_ref=ref, pressure=y, pressure_measured=sensor.measure(y),
        motor_pwm=um, valve_pwm=uv, motor_speed=raw[:, K.O_W].copy(),
        motor_current=raw[:, K.O_IM].copy(), power_motor_w=raw[:, K.O_PMOT].copy(),
        power_valve_w=raw[:, K.O_PVAL].copy(), valve_position=raw[:, K.O_X].copy(),
        hydraulic_work_j=plant.hydraulic_work_j, dt_s=dt, controller_dt_s=controller.dt_s,
        maneuver=maneuver.name, controller=getattr(controller, "name", type(controller).__name__),
        pedal=pedal,
        brake_assist=(np.concatenate([np.repeat(np.array(ba, dtype=float), n_ctrl)[:n], [0.0]])
                      if ba else None),
        ba_trigger_s=getattr(controller, "first_trigger_s", None) if ba else None,
    )

