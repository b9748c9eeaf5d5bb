"""The relay baseline (``ehb.control.relay``).

Reference values: the commands are worked out by hand from the law (full motor
below ref - band, full valve above ref + band, else off); the closed-loop rise
against ``ehb.sim.limits.time_optimal_t90`` (the same plant at full motor PWM
from rest, the physical limit the relay should reach).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehb.control.base import Controller, PwmCommand
from ehb.control.relay import Relay, RelaySettings
from ehb.params import PlantParams
from ehb.sim import compute_metrics, simulate
from ehb.sim.controllers import make_controller
from ehb.sim.limits import time_optimal_t90
from ehb.sim.maneuvers import step


@pytest.mark.parametrize(("ref", "meas", "band", "expected"), [
    (8.0, 0.0, 0.2, (1.0, 0.0)),     # far below: full motor
    (8.0, 7.79, 0.2, (1.0, 0.0)),    # e = 0.21 > 0.2
    (8.0, 7.81, 0.2, (0.0, 0.0)),    # e = 0.19: hold
    (8.0, 8.0, 0.2, (0.0, 0.0)),
    (8.0, 8.19, 0.2, (0.0, 0.0)),    # e = -0.19: hold
    (8.0, 8.21, 0.2, (0.0, 1.0)),    # e = -0.21 < -0.2: full valve
    (0.0, 3.0, 0.2, (0.0, 1.0)),
    (5.0, 4.6, 0.5, (0.0, 0.0)),     # a wider band holds e = 0.4
    (5.0, 4.4, 0.5, (1.0, 0.0)),
    (5.0, 4.99, 0.0, (1.0, 0.0)),    # no band: any error acts
    (5.0, 5.0, 0.0, (0.0, 0.0)),
])
def test_commands_by_hand(ref: float, meas: float, band: float,
                          expected: tuple[float, float]) -> None:
    relay = Relay(RelaySettings(band_mpa=band))
    cmd = relay.step(0.0, ref, meas)
    assert cmd == PwmCommand(*expected, brake_assist=False)
    assert relay.step(1.23, ref, meas, None) == cmd      # no state: the same again


def test_meets_the_contract_and_never_drives_both() -> None:
    relay = Relay()
    assert isinstance(relay, Controller)
    assert relay.name == "relay" and relay.dt_s == 0.01
    rng = np.random.default_rng(0)
    for ref, meas in rng.uniform(0.0, 15.0, size=(200, 2)):
        cmd = relay.step(0.0, float(ref), float(meas))
        assert cmd.motor_pwm in (0.0, 1.0) and cmd.valve_pwm in (0.0, 1.0)
        assert not (cmd.motor_pwm and cmd.valve_pwm)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"band_mpa": -0.1}, "band_mpa must be a finite pressure >= 0"),
    ({"band_mpa": math.nan}, "band_mpa must be a finite pressure >= 0"),
    ({"band_mpa": True}, "band_mpa must be a finite pressure >= 0"),
    ({"dt_s": 0.0}, "dt_s must be a finite interval > 0"),
    ({"dt_s": math.inf}, "dt_s must be a finite interval > 0"),
])
def test_bad_settings_say_what_is_wrong(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RelaySettings(**kwargs)


def test_registered_by_name_at_the_motor_interval() -> None:
    relay = make_controller("relay", PlantParams())
    assert isinstance(relay, Relay) and relay.dt_s == 0.01
    assert relay.settings.band_mpa == 0.2


@pytest.mark.parametrize("target", [5.0, 8.0])
def test_step_rises_as_fast_as_full_pwm(target: float) -> None:
    # the relay runs the motor at full PWM from the step until it is within
    # 0.2 MPa: its t90 is the physical limit's, up to the sensor's sample-and-hold
    params = PlantParams()
    m = step(target)
    met = compute_metrics(simulate(m, Relay(), params), m)
    t90_full = time_optimal_t90(params, target)
    assert met.t90_s is not None
    assert met.t90_s == pytest.approx(t90_full, rel=0.03)
