"""The compiled closed loop is the Python loop: same commands, same pressures.

Reference: ``ehb.sim.simulate`` with the Python controller objects, the
readable implementation (STYLE habit 14). Every maneuver of ``ehb simulate
--list`` runs through both loops with each compiled controller and the same
seed (the same pre-drawn sensor noise). On this interpreter the two agree bit
for bit: the twins do every floating-point operation in the Python code's
order, and ``py_sum_dot`` adds as the running interpreter's ``sum`` does
(sequentially up to 3.11, Neumaier-compensated from 3.12). The 1e-9 MPa bound
on the pressure is what the issue asks for; the PWM commands must be equal.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace
from operator import mul

import numpy as np
import pytest

from ehb.control.base import Controller
from ehb.control.compiled import pack_controller
from ehb.control.twins import COMPENSATED_SUM, py_sum, py_sum_dot
from ehb.params import PlantParams
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.results import SimResult
from ehb.sim.compiled import COMPILED, simulate_compiled
from ehb.sim.controllers import MOTOR_GPC, make_controller
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import MANEUVERS, make_maneuver

ALL_MANEUVERS = [*MANEUVERS, *PEDAL_MANEUVERS]
#: the pressure bound of the issue; PWM commands must match exactly
PRESSURE_TOL_MPA = 1e-9
#: every array of a SimResult besides the commands and the pressure
OTHER_SIGNALS = ("t", "pressure_ref", "pressure_measured", "motor_speed", "motor_current",
                 "power_motor_w", "power_valve_w", "valve_position")


@pytest.fixture(scope="module")
def controllers(params: PlantParams) -> dict[str, Controller]:
    return {name: make_controller(name, params) for name in sorted(COMPILED)}


def assert_same_run(a: SimResult, b: SimResult) -> None:
    """Commands equal, pressure within 1e-9 MPa, every other signal equal."""
    assert np.array_equal(a.motor_pwm, b.motor_pwm)
    assert np.array_equal(a.valve_pwm, b.valve_pwm)
    dy = np.max(np.abs(a.pressure - b.pressure))
    assert dy <= PRESSURE_TOL_MPA
    for name in OTHER_SIGNALS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.hydraulic_work_j == b.hydraulic_work_j
    assert (a.maneuver, a.controller, a.dt_s, a.controller_dt_s) == (
        b.maneuver, b.controller, b.dt_s, b.controller_dt_s)


@pytest.mark.parametrize("maneuver", ALL_MANEUVERS)
@pytest.mark.parametrize("controller", sorted(COMPILED))
def test_compiled_loop_equals_python_loop(maneuver: str, controller: str,
                                          controllers: dict[str, Controller],
                                          params: PlantParams) -> None:
    m = make_maneuver(maneuver)
    ctrl = controllers[controller]
    py = simulate(m, ctrl, params, seed=7)
    cc = simulate_compiled(m, ctrl, params, seed=7)
    assert_same_run(py, cc)
    # the run did something: the commands are not trivially equal
    assert np.count_nonzero(py.motor_pwm) + np.count_nonzero(py.valve_pwm) > 0
    if py.pedal is not None:
        assert cc.pedal is not None
        np.testing.assert_array_equal(py.pedal.reference_mpa, cc.pedal.reference_mpa)
        np.testing.assert_array_equal(py.brake_assist, cc.brake_assist)
        assert py.ba_trigger_s == cc.ba_trigger_s


@pytest.mark.parametrize("maneuver", ["step", "track", "sine", "pedal-fast-release"])
def test_the_two_variable_qp_path_is_the_same(maneuver: str, params: PlantParams) -> None:
    # the paper's Np = 8, Nu = 2 (Figure 20) goes through box2; another seed
    settings = replace(MOTOR_GPC, Np=8, Nu=2, gamma=0.1)
    ctrl = make_controller("gpc-dz", params, motor_gpc=settings)
    m = make_maneuver(maneuver)
    assert_same_run(simulate(m, ctrl, params, seed=3), simulate_compiled(m, ctrl, params, seed=3))


def test_another_plant_and_a_slower_sensor(params: PlantParams) -> None:
    # a softer wheel cylinder and a 250 Hz pressure sensor (held over 4 ticks,
    # sampled only at controller ticks): the twin reads both from the objects
    p = params.replace(wheel={"bulk_modulus_pa": 1.3e8}, sensor={"pressure_rate_hz": 250.0})
    for name in ("pid-dz", "gpc"):
        ctrl = make_controller(name, p)
        m = make_maneuver("staircase")
        assert_same_run(simulate(m, ctrl, p, seed=11), simulate_compiled(m, ctrl, p, seed=11))


def test_controllers_without_a_twin_are_refused(params: PlantParams) -> None:
    with pytest.raises(ValueError, match="SelfTuningGPC"):
        pack_controller(make_controller("stgpc-dz", params))
    with pytest.raises(ValueError, match="Nu <= 2"):
        pack_controller(make_controller("gpc", params, motor_gpc=replace(MOTOR_GPC, Nu=3)))


def test_sum_twins_add_as_this_interpreters_sum() -> None:
    # reference: the builtin sum (compensated from CPython 3.12 on)
    rng = random.Random(5)
    for _ in range(2000):
        n = rng.randint(0, 9)
        a = [rng.uniform(-1, 1) * 10.0 ** rng.randint(-4, 4) for _ in range(n)]
        b = [rng.uniform(-1, 1) * 10.0 ** rng.randint(-4, 4) for _ in range(n)]
        ref = sum(map(mul, a, b))
        got = py_sum_dot(np.array([a]), 0, 0, np.array(b), 0, n)
        assert got == ref or (got == 0.0 and ref == 0.0)
        assert py_sum(np.array(a), n) == sum(a) or (n == 0 and sum(a) == 0)
    # a case the two ways of adding tell apart (1e16 + 1 - 1e16)
    x = np.array([1e16, 1.0, -1e16])
    assert py_sum(x, 3) == (1.0 if COMPENSATED_SUM else 0.0) == sum(x.tolist())
    assert math.isfinite(py_sum(x, 3))


def test_hold_scan_compiled_equals_the_plain_scan() -> None:
    # metrics' hold search is compiled; its plain-Python source is the reference
    from ehb.sim import metrics

    rng = np.random.default_rng(2)
    for ref in [make_maneuver(n).reference(np.arange(0, 10.0, 1e-3)) for n in MANEUVERS] + [
            np.round(rng.normal(3.0, 0.02, 5000), 2), np.zeros(3), np.zeros(1)]:
        for min_len, tol in [(300, 0.03), (2, 0.0), (50, 0.1)]:
            np.testing.assert_array_equal(metrics._hold_ends_fn(ref, min_len, tol),
                                          metrics._hold_ends(ref, min_len, tol))


@pytest.mark.parametrize("maneuver", ALL_MANEUVERS)
@pytest.mark.parametrize("nu", [1, 2])
def test_reference_prediction_compiled_equals_python(maneuver: str, nu: int,
                                                     params: PlantParams) -> None:
    """gpc-dz with ``--predict`` (ehb.control.prediction): the twin's median rate, lead
    and ramp term give the Python loop's commands on every maneuver, on both QP paths."""
    from ehb.control.prediction import PredictionSettings

    settings = replace(MOTOR_GPC, Nu=nu, Np=10) if nu == 2 else None
    ctrl = make_controller("gpc-dz", params, motor_gpc=settings,
                           prediction=PredictionSettings(window=5 if nu == 1 else 3))
    m = make_maneuver(maneuver)
    assert_same_run(simulate(m, ctrl, params, seed=5), simulate_compiled(m, ctrl, params, seed=5))
