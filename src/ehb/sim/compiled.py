"""The multi-rate closed loop compiled whole with numba (the twin of ``ehb.sim.simulate``).

``simulate_compiled`` runs the library plant and a ``MotorValveController``
(``pid``, ``pid-dz``, ``gpc``, ``gpc-dz``) as one compiled function: per
controller tick the pressure sensor (the same pre-drawn noise sequence as
``PressureSensor``, quantisation, clipping, sample-and-hold), the controller's
compiled twin (``ehb.control.twins.split_step``) and the plant kernel
advanced over the control period (through ``ehb.plant.embed``). The schedule
is the Python loop's (``ehb.sim.loop``): the pedal chain does not depend on the
plant, so it runs before the loop and hands its reference in.

It is the same algorithm as ``simulate`` on the same objects: the controller's
numbers are read from the built Python controller (``pack_controller``), the
plant's from the built ``Plant``. ``tests/test_compiled_loop.py`` runs every
maneuver through both and requires the same commands and pressures.

Not compiled: ``stgpc-dz`` (its FFRLS re-designs the predictor with numpy
while it runs; a twin would be a second implementation of the identification)
and GPCs with ``Nu > 2`` or preview (the active-set QP); ``pack_controller``
refuses them and ``ehb.sim.batch`` runs them through ``simulate``.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ehb.control.base import Controller, PedalInput, PwmCommand
from ehb.control.compiled import CompiledController, pack_controller
from ehb.control.twins import split_step
from ehb.jit import pmax, pmin
from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant.embed import HAVE_NUMBA, STATE_Y, kernel, kernel_arrays
from ehb.plant.sensors import PressureSensor
from ehb.results import SimResult
from ehb.sim.loop import _Schedule, _schedule
from ehb.sim.maneuvers import Maneuver

#: controllers (by CLI name) with a compiled twin
COMPILED = frozenset({"pid", "pid-dz", "gpc", "gpc-dz"})

_advance = kernel()


def _loop(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, n: int, n_ctrl: int, dt: float,
          ref: Any, w: Any, every: int, noise: float, resolution: float, offset: float,
          lo: float, hi: float,
          sf: Any, ss: Any, mcf: Any, mcs: Any, mh: Any, mm: Any, mtt: Any,
          vcf: Any, vcs: Any, vh: Any, vm: Any, vtt: Any,
          mul: Any, mvl: Any, vul: Any, vvl: Any,
          um_out: Any, uv_out: Any) -> None:  # pragma: no cover - jit
    """The loop of ``_simulate_library``: sensor -> controller -> PWM -> plant, per period."""
    held = math.nan
    for k in range(0, n, n_ctrl):
        # sensor (PressureSensor.sample): held between its sample ticks
        if k % every == 0:
            v = X[STATE_Y] * 1e-6 + offset + noise * w[k]
            if resolution > 0.0:
                v = round(v / resolution) * resolution
            held = pmin(pmax(v, lo), hi)
        # reference -> controller -> PWM
        vmot, vval = split_step(sf, ss, mcf, mcs, mh, mm, mtt, vcf, vcs, vh, vm, vtt,
                                mul, mvl, vul, vvl, ref[k], held)
        nn = min(n_ctrl, n - k)
        for j in range(k, k + nn):
            um_out[j] = vmot
            uv_out[j] = vval
        # PWM -> plant, held over the control period
        _advance(P, X, bufq, bufx, vmot, vval, nn, out, k + 1)
    if n > 0:
        um_out[n] = um_out[n - 1]
        uv_out[n] = uv_out[n - 1]


def _measure(y: Any, w: Any, every: int, noise: float, resolution: float, offset: float,
             lo: float, hi: float, out: Any) -> None:  # pragma: no cover - jit
    """``PressureSensor.measure``: the whole run's readings, held between samples."""
    held = 0.0
    for j in range(y.shape[0]):
        if j % every == 0:
            v = y[j] + offset + noise * w[j]
            if resolution > 0.0:
                v = round(v / resolution) * resolution
            held = min(max(v, lo), hi)      # np.clip
        out[j] = held


def _compile(fn: Any) -> Any:
    if not HAVE_NUMBA or os.environ.get("EHB_NO_NUMBA", "") not in ("", "0"):
        return fn
    from ehb.jit import njit_cached

    # without numba's reference counting (the loop allocates nothing): each array
    # handed to a twin cost an atomic count up and down, about 300 ns a control step;
    # the cache is dropped when a twin compiled into the loop changes
    return njit_cached(fn, depends=("ehb.control.compiled", "ehb.control.twins", "ehb.maps",
                                    "ehb.control.qp", "ehb.jit", "ehb.control.gpc",
                                    "ehb.plant.embed",
                                    "ehb.plant.kernel"), nogil=True, _nrt=False)


_loop_fn = _compile(_loop)
_measure_fn = _compile(_measure)
#: whether the loop is numba-compiled (else the same code runs as plain Python)
LOOP_COMPILED = _loop_fn is not _loop


def schedule(maneuver: Maneuver, cc: CompiledController, plant: Plant, seed: int) -> _Schedule:
    """The run's tick grid and reference, as ``simulate`` makes it (the pedal chain
    for pedal maneuvers: it depends on ``seed`` and the sensor, not on the plant)."""
    return _schedule(maneuver, _Timing(cc), plant.dt_s, plant.params, seed)


def noise_sequence(params: PlantParams, seed: int, n_ticks: int) -> np.ndarray:
    """The pressure sensor's noise draws of ticks ``0..n_ticks-1`` for ``seed``
    (those of ``simulate``'s ``PressureSensor``)."""
    rng = np.random.default_rng(seed)
    return PressureSensor(params.sensor, params.solver.plant_dt_s, rng).noise_sequence(n_ticks)


def run_compiled(maneuver: Maneuver, cc: CompiledController, plant: Plant, seed: int,
                 controller_name: str | None = None, sched: _Schedule | None = None,
                 noise: np.ndarray | None = None) -> SimResult:
    """The compiled loop on a packed controller ``cc`` and a library ``plant``.

    ``sched`` is ``schedule(maneuver, cc, plant, seed)`` and ``noise`` is
    ``noise_sequence(plant.params, seed, n)`` (``n`` at least the run's ticks
    + 1) if the caller has them: a batch reuses them across runs of one
    maneuver and one seed. ``plant`` is reset here.
    """
    dt = plant.dt_s
    s = sched if sched is not None else schedule(maneuver, cc, plant, seed)
    n, n_ctrl = s.n, s.n_ctrl
    sensor = PressureSensor(plant.params.sensor, dt)         # its constants; noise below
    plant.reset(s.p0)
    trace = PlantTrace(n + 1)
    plant.write_state(trace, 0)
    ka = kernel_arrays(plant, trace)
    ss, mcs, mh, vcs, vh = cc.state()
    um = np.zeros(n + 1)
    uv = np.zeros(n + 1)
    ref = np.ascontiguousarray(s.ref, dtype=float)
    w = noise if noise is not None else noise_sequence(plant.params, seed, n + 1)
    if w.shape[0] < n + 1:
        raise ValueError(f"noise has {w.shape[0]} draws; the run needs {n + 1}")
    _loop_fn(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, n, n_ctrl, dt, ref, w, sensor.every,
             sensor.noise, sensor.resolution, sensor.offset, sensor.lo, sensor.hi,
             cc.sf, ss, cc.motor_cf, mcs, mh, cc.motor_m, cc.motor_tt,
             cc.valve_cf, vcs, vh, cc.valve_m, cc.valve_tt,
             cc.motor_ul, cc.motor_vl, cc.valve_ul, cc.valve_vl, um, uv)
    y = trace.pressure_mpa
    y_meas = np.empty(n + 1)
    _measure_fn(y, w, sensor.every, sensor.noise, sensor.resolution, sensor.offset,
                sensor.lo, sensor.hi, y_meas)
    pedal = s.pedal
    return SimResult(
        t=s.t, pressure_ref=s.ref, pressure=y, pressure_measured=y_meas,
        motor_pwm=um, valve_pwm=uv, motor_speed=trace.motor_speed_rad_s,
        motor_current=trace.motor_current_a, power_motor_w=trace.motor_power_w,
        power_valve_w=trace.valve_power_w, valve_position=trace.valve_position,
        hydraulic_work_j=plant.hydraulic_work_j, dt_s=dt, controller_dt_s=cc.dt_s,
        maneuver=maneuver.name, controller=controller_name or cc.name, pedal=pedal,
        brake_assist=np.zeros(n + 1) if pedal is not None else None, ba_trigger_s=None,
    )


class _Timing:
    """A packed controller's name and period, for the loop's schedule (which reads
    only ``dt_s``); it is stepped inside the compiled loop, never through here."""

    def __init__(self, cc: CompiledController) -> None:
        self.dt_s = cc.dt_s
        self.name = cc.name

    def reset(self) -> None:  # pragma: no cover - the schedule does not reset
        pass

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:  # pragma: no cover
        raise TypeError("a packed controller is stepped inside the compiled loop only")


def simulate_compiled(maneuver: Maneuver, controller: Controller,
                      params: PlantParams | None = None, *, seed: int = 0) -> SimResult:
    """``ehb.sim.simulate(maneuver, controller, params, seed=seed)``, compiled.

    Parameters
    ----------
    maneuver : Maneuver
        Reference profile (or pedal profile), duration and initial pressure.
    controller : Controller
        A ``MotorValveController`` of PID/PI or GPC channels (``pid``,
        ``pid-dz``, ``gpc``, ``gpc-dz`` of ``make_controller``, GPCs with
        ``Nu <= 2`` and no preview). Read, not stepped: it keeps its state.
    params : PlantParams, optional
        The library plant's parameters (default: the calibrated car).
    seed : int
        Seed of the sensor noise (pressure sensor, pedal sensor).

    Returns
    -------
    SimResult
        The same record as ``simulate`` gives for the library plant.

    Raises
    ------
    ValueError
        For a controller without a compiled twin (the message says which part).
    """
    plant = Plant(params)
    return run_compiled(maneuver, pack_controller(controller), plant, seed, controller.name)
