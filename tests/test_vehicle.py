"""The longitudinal vehicle (ehb.vehicle) and ``ehb simulate --vehicle``.

Reference values: a hand calculation (constant deceleration, d = v0^2 / (2 a)),
the peaks of Burckhardt's law as Kiencke and Nielsen (2005, §7.2) tabulate
them, the ECE R13-H definition of the MFDD, and the static lock condition of a
braked axle with load transfer (Gillespie 1992, ch. 3).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from ehb.cli import main
from ehb.vehicle import G_M_S2, ROADS, VehicleParams, simulate_stop, stopping_metrics

NO_DRAG = VehicleParams(drag_coefficient=0.0, rolling_resistance=0.0)


def test_constant_deceleration_matches_the_hand_calculation() -> None:
    # a = sum(T) / R / (m + 4 J (1 - s) / R^2): the wheels' inertia slows with the car;
    # with the slip small (s ~ 0.03 here) the hand value takes s = 0
    veh, p_mpa, v0 = NO_DRAG, 4.0, 20.0
    kf, kr = veh.brake_gain_nm_per_mpa()
    R = veh.wheel_radius_m
    a = 2 * (kf + kr) * p_mpa / R / (veh.mass_kg + 4 * veh.wheel_inertia_kg_m2 / R ** 2)
    t = np.arange(0.0, 1.0, 1e-3)
    run = simulate_stop(t, np.full_like(t, p_mpa), v0, veh)
    m = stopping_metrics(run, 0.0)
    assert run.stopped
    assert m["stopping_distance_m"] == pytest.approx(v0 ** 2 / (2 * a), rel=5e-3)
    assert m["time_to_stop_s"] == pytest.approx(v0 / a, rel=5e-3)
    # constant deceleration: the MFDD of ECE R13-H is that deceleration
    assert m["mean_fully_developed_decel_m_s2"] == pytest.approx(a, rel=5e-3)
    assert m["wheel_lock_front_s"] is None and m["wheel_lock_rear_s"] is None


def test_burckhardt_peaks_as_tabulated() -> None:
    # Kiencke and Nielsen (2005): dry asphalt mu_max 1.17 at s 0.17; wet 0.80 at 0.13
    s, mu = ROADS["dry"].peak()
    assert (s, mu) == (pytest.approx(0.17, abs=0.005), pytest.approx(1.17, abs=0.005))
    s, mu = ROADS["wet"].peak()
    assert (s, mu) == (pytest.approx(0.13, abs=0.005), pytest.approx(0.80, abs=0.005))


def test_front_axle_locks_first_near_the_static_lock_pressure() -> None:
    # the front axle locks when its brake force passes mu* Fz_f with Fz_f loaded by the
    # deceleration z g of both axles' brake forces: p* = mu* m g b / L / (cf - mu* h/L sum c)
    veh = replace(NO_DRAG, road="wet")
    kf, kr = veh.brake_gain_nm_per_mpa()
    R, L, h = veh.wheel_radius_m, veh.wheelbase_m, veh.cg_height_m
    cf, cr = 2 * kf / R, 2 * kr / R                      # N per MPa, each axle
    mu = ROADS["wet"].peak()[1]
    b = L - veh.cg_to_front_m
    p_star = mu * veh.mass_kg * G_M_S2 * b / L / (cf - mu * h / L * (cf + cr))
    t = np.arange(0.0, 5.0, 1e-3)
    run = simulate_stop(t, 2.0 * t, 30.0, veh)           # a 2 MPa/s ramp
    # the wheel passes the peak slip near p*, then spins down to lock
    s_peak = ROADS["wet"].peak()[0]
    i = int(np.argmax(run.slip_front > s_peak))
    assert run.pressure_mpa[i] == pytest.approx(p_star, rel=0.05)
    m = stopping_metrics(run, 0.0)
    assert m["wheel_lock_front_s"] is not None
    assert m["wheel_lock_rear_s"] is None or m["wheel_lock_rear_s"] > m["wheel_lock_front_s"]


def test_bad_vehicle_settings_say_what_to_do() -> None:
    with pytest.raises(ValueError, match="road 'ice' is not known; choose one of dry, wet"):
        VehicleParams(road="ice")
    with pytest.raises(ValueError, match="cg_to_front_m"):
        VehicleParams(cg_to_front_m=3.0)
    with pytest.raises(ValueError, match="initial speed"):
        simulate_stop(np.array([0.0, 1.0]), np.zeros(2), 0.0)


def test_simulate_vehicle_brake_assist_stops_shorter(capsys) -> None:
    keys = {"stopping_distance_m", "time_to_stop_s", "mean_fully_developed_decel_m_s2",
            "time_to_decel_s", "wheel_lock_front_s", "wheel_lock_rear_s"}
    runs = {}
    for ba in ([], ["--brake-assist"]):
        assert main(["simulate", "--maneuver", "pedal-fast-apply", "--controller", "gpc-dz",
                     *ba, "--vehicle", "--json"]) == 0
        runs[bool(ba)] = json.loads(capsys.readouterr().out)
    assert keys <= set(runs[False]) and keys <= set(runs[True])
    assert runs[True]["stopping_distance_m"] < runs[False]["stopping_distance_m"]
    assert runs[True]["time_to_decel_s"] < runs[False]["time_to_decel_s"]
    # from 100 km/h a car cannot stop in less than v0^2 / (2 mu* g) on dry asphalt
    v0 = 100 / 3.6
    assert runs[True]["stopping_distance_m"] > v0 ** 2 / (2 * ROADS["dry"].peak()[1] * G_M_S2)
    assert math.isclose(runs[True]["brake_onset_s"], 0.7, abs_tol=1e-9)
