"""PID channels, the eq-40 supervisor and the motor/valve split."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehb.control import (
    HOLD,
    MOTOR,
    NO_DEAD_ZONE,
    PID,
    VALVE,
    ErrorDeadZone,
    MotorPID,
    MotorValveController,
    PIDSettings,
    ValvePI,
)
from ehb.maps import InputMap


def test_pid_by_hand() -> None:
    s = PIDSettings(kp=0.2, ki=0.5, kd=0.01, dt_s=0.01, derivative_filter_s=0.0)
    pid = PID(s)
    # first step: no derivative yet; u = kp*e + ki*e*dt
    assert pid.step(0.0, 2.0, 0.0) == pytest.approx(0.2 * 2 + 0.5 * 2 * 0.01)
    # second: derivative on measurement -kd*(1.0 - 0.0)/dt = -1.0
    expected = 0.2 * 1.0 + (0.5 * 2 * 0.01 + 0.5 * 1.0 * 0.01) - 0.01 * 1.0 / 0.01
    assert pid.step(0.0, 2.0, 1.0) == pytest.approx(max(0.0, expected))


def test_no_derivative_kick_on_reference_step() -> None:
    s = PIDSettings(kp=0.0, ki=0.0, kd=1.0, dt_s=0.01, derivative_filter_s=0.0)
    pid = PID(s)
    pid.step(0.0, 0.0, 0.5)
    assert pid.step(0.0, 8.0, 0.5) == 0.0       # reference jumps, measurement does not


def test_anti_windup() -> None:
    s = PIDSettings(kp=1.0, ki=10.0, kd=0.0, dt_s=0.01)
    pid = PID(s)
    for _ in range(500):
        assert pid.step(0.0, 8.0, 0.0) == 1.0   # saturated for 5 s
    assert pid.integral <= 1.0
    # once the error reverses, the output leaves saturation at once
    assert pid.step(0.0, 0.0, 0.5) < 0.5


def test_valve_pi_opens_for_zero_reference() -> None:
    v = ValvePI(PIDSettings(kp=2.0, ki=4.0, kd=0.0, dt_s=0.02))
    assert v.step(0.0, 0.0, 5.0) == 1.0
    assert v.step(0.02, 5.0, 5.0) < 1.0


def test_supervisor_eq40_by_hand() -> None:
    dz = ErrorDeadZone(km=0.05, kv=0.05)
    assert dz.mode(8.0, 7.5) == MOTOR        # e = 0.5 > 0.4
    assert dz.mode(8.0, 7.7) == HOLD
    assert dz.mode(8.0, 8.3) == HOLD
    assert dz.mode(8.0, 8.5) == VALVE        # e = -0.5 < -0.4
    assert NO_DEAD_ZONE.mode(8.0, 7.99) == MOTOR
    assert NO_DEAD_ZONE.mode(8.0, 8.01) == VALVE
    with pytest.raises(ValueError, match="km"):
        ErrorDeadZone(km=0.8)


def _split(dz: ErrorDeadZone) -> MotorValveController:
    return MotorValveController(
        MotorPID(PIDSettings(kp=0.2, ki=0.5, kd=0.01, dt_s=0.01)),
        ValvePI(PIDSettings(kp=2.0, ki=4.0, kd=0.0, dt_s=0.02)),
        dz, InputMap.dead_zone(0.3), InputMap.dead_zone(0.1, 0.9))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 15.0), st.floats(0.0, 15.0)), min_size=1, max_size=60),
       st.booleans())
def test_split_never_drives_both_and_stays_in_range(seq, dead_zone: bool) -> None:
    ctl = _split(ErrorDeadZone() if dead_zone else NO_DEAD_ZONE)
    for k, (r, y) in enumerate(seq):
        cmd = ctl.step(k * 0.01, r, y)
        assert 0.0 <= cmd.motor_pwm <= 1.0 and 0.0 <= cmd.valve_pwm <= 1.0
        assert cmd.motor_pwm == 0.0 or cmd.valve_pwm == 0.0
        assert not math.isnan(cmd.motor_pwm + cmd.valve_pwm)


def test_valve_channel_runs_every_second_step() -> None:
    calls = []

    class Spy:
        dt_s = 0.02

        def reset(self) -> None:
            pass

        def step(self, t_s: float, r: float, y: float) -> float:
            calls.append(y)
            return 0.5

    ctl = MotorValveController(MotorPID(PIDSettings(0.2, 0.5, 0.0, 0.01)), Spy(), NO_DEAD_ZONE,
                               InputMap.dead_zone(0.3), InputMap.dead_zone(0.1, 0.9))
    for k in range(10):
        ctl.step(k * 0.01, 1.0, 2.0 + k)
    assert calls == [2.0, 4.0, 6.0, 8.0, 10.0]


def test_channel_rates_must_be_whole_multiples() -> None:
    with pytest.raises(ValueError, match="whole multiple"):
        MotorValveController(MotorPID(PIDSettings(0.2, 0.5, 0.0, 0.01)),
                             ValvePI(PIDSettings(2.0, 4.0, 0.0, 0.015)), NO_DEAD_ZONE,
                             InputMap.dead_zone(0.3), InputMap.dead_zone(0.1, 0.9))


def test_marginal_start_needs_confirmation() -> None:
    # confirm=2: an error just past the band (one noisy sample) starts nothing,
    # the same error on two steps does, a large error acts at once
    dz = ErrorDeadZone(km=0.05, kv=0.05, confirm=2)
    ctl = _split(dz)
    assert ctl.step(0.0, 4.0, 3.78).motor_pwm == 0.0        # e = 0.22 > 0.2, marginal
    assert ctl.step(0.01, 4.0, 3.9).motor_pwm == 0.0        # back inside: forgotten
    assert ctl.step(0.02, 4.0, 3.78).motor_pwm == 0.0
    assert ctl.step(0.03, 4.0, 3.78).motor_pwm > 0.0        # asked twice: starts
    fresh = _split(dz)
    assert fresh.step(0.0, 4.0, 3.0).motor_pwm > 0.0        # e = 1.0 > 2 x band: at once
    with pytest.raises(ValueError, match="confirm"):
        ErrorDeadZone(confirm=0)
