"""Each subsystem of the plant against a hand-derived value or the paper's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehb.params import PlantParams
from ehb.plant import Plant
from ehb.plant.continuous import continuous_poles
from ehb.plant.nominal import motor_map, valve_map, valve_open_fraction


def _total_compliance(params: PlantParams) -> float:
    """Hose plus wheel compliance Hh + Vw/beta (m^3/Pa)."""
    wheel = params.wheel.volume_m3 / params.wheel.bulk_modulus_pa
    return params.line.hose_compliance_m3_per_pa + wheel


def test_linearised_poles_match_eq17(params: PlantParams) -> None:
    # docs/model.md §11: eq 17 has poles 0.9761 and 0.8659 at Ts = 10 ms; the issue asks
    # for "about" these before identification closes the loop (issue 3).
    s = continuous_poles(params)
    z = np.exp(s[:2].real * 0.01)
    assert z[0] == pytest.approx(0.9761, abs=0.005)
    assert z[1] == pytest.approx(0.8659, abs=0.005)
    assert np.exp(s[2].real * 0.01) < 0.1        # the hose RC mode is fast


def test_stall_pressure_is_static_gain(params: PlantParams) -> None:
    # Hand: at standstill of the flow balance, Cemf*(Vs - Cemf*w)/Rm - Tc = D*p/eta
    # with the pump's leak flow D*w = kleak*p small; the pressure per unit of
    # linearised input u = (v - vc)/(1 - vc) is eq 17's 28.3 MPa (docs/model.md §3).
    m, pu = params.motor, params.pump
    torque = m.emf_constant_vs * m.supply_voltage_v / m.resistance_ohm - m.coulomb_friction_nm
    p_hand = pu.mech_efficiency * torque / pu.displacement_m3_per_rad * 1e-6
    assert p_hand == pytest.approx(28.34, rel=0.03)
    plant = Plant(params)
    chunk = plant.advance(1.0, 0.0, 8000)
    assert chunk.pressure_mpa[-1] == pytest.approx(p_hand, rel=0.03)


def test_motor_dead_zone_below_pwm_03(params: PlantParams) -> None:
    # Figure 5a: PWM below about 0.3 gives no flow.
    plant = Plant(params)
    chunk = plant.advance(0.29, 0.0, 500)
    assert np.all(chunk.motor_speed_rad_s == 0.0)
    assert np.all(chunk.pressure_mpa == 0.0)
    # stalled current is Vs*um/Rm (eq 1 with w = 0)
    assert chunk.motor_current_a[-1] == pytest.approx(12.0 * 0.29 / 0.08)
    plant.reset()
    chunk = plant.advance(0.32, 0.0, 500)
    assert chunk.motor_speed_rad_s[-1] > 0.0
    assert chunk.pressure_mpa[-1] > 0.1
    assert motor_map(params).dead_zone_end == pytest.approx(0.30, abs=0.01)


def test_torque_speed_droop(params: PlantParams) -> None:
    # The motor slows as pressure rises (eq 1-2): its speed while pumping through
    # 20 MPa is well below its speed at 5 MPa.
    plant = Plant(params)
    chunk = plant.advance(1.0, 0.0, 6000)
    y, w = chunk.pressure_mpa, chunk.motor_speed_rad_s
    assert w[np.argmax(y > 20.0)] < 0.6 * w[np.argmax(y > 5.0)]


def test_steady_state_flow_and_torque_balance(params: PlantParams) -> None:
    # Motor at full PWM against the fully open valve settles where, by hand,
    # torque:  Cemf*(Vs - Cemf*w)/Rm = kfric*w + Tc + D*pTi/eta     (eqs 1-2)
    # flow:    D*w - kleak*pTi = Cv*av*pH^theta_v + kleak_w*y        (eqs 2, 6, 7)
    # with pTi = pH + RT*q (eq 3) and y = pH less the hose drop of the leak flow.
    plant = Plant(params)
    chunk = plant.advance(1.0, 1.0, 3000)
    m, pu, ln, v = params.motor, params.pump, params.line, params.valve
    w, pH = chunk.motor_speed_rad_s[-1], chunk.hose_pressure_mpa[-1] * 1e6
    q = v.discharge_coeff * v.orifice_area_m2 * pH ** v.exponent
    pTi = pH + ln.tube_resistance_pa_s_per_m3 * chunk.pump_flow_cm3_s[-1] * 1e-6
    bm = m.viscous_friction_nms + m.emf_constant_vs ** 2 / m.resistance_ohm
    w_hand = (m.emf_constant_vs * m.supply_voltage_v / m.resistance_ohm - m.coulomb_friction_nm
              - pu.displacement_m3_per_rad * pTi / pu.mech_efficiency) / bm
    assert w == pytest.approx(w_hand, rel=1e-3)
    leak = params.wheel.leak_m3_per_s_pa * chunk.pressure_mpa[-1] * 1e6
    assert pu.displacement_m3_per_rad * w - pu.leak_m3_per_s_pa * pTi == pytest.approx(
        q + leak, rel=1e-4)
    assert chunk.pressure_mpa[-1] == pytest.approx(pH * 1e-6, rel=1e-4)
    assert chunk.motor_current_a[-1] == pytest.approx(
        (m.supply_voltage_v - m.emf_constant_vs * w) / m.resistance_ohm, rel=1e-3)


def test_release_rate_follows_orifice_law(params: PlantParams) -> None:
    # eq 6 with the valve fully open: (Ch + Cw) dy/dt = -Cv*av*y^theta_v
    # (hose and wheel move together at release rates). Slope measured at 4 MPa.
    plant = Plant(params)
    plant.reset(pressure_mpa=8.0)
    chunk = plant.advance(0.0, 1.0, 1500)
    y = chunk.pressure_mpa
    k = int(np.argmax(y < 4.0))
    slope = (y[k + 5] - y[k - 5]) / 0.010 * 1e6
    C = _total_compliance(params)
    Kv = params.valve.discharge_coeff * params.valve.orifice_area_m2
    p = y[k] * 1e6
    slope_hand = -Kv * p ** params.valve.exponent / C
    assert slope == pytest.approx(slope_hand, rel=0.05)
    # docs/model.md §7, §11: full-duty release from 8 MPa to 0.1 MPa in about 0.8 s
    t01 = (np.argmax(y < 0.1) + 1) * 1e-3
    assert 0.6 < t01 < 1.2


def test_holding_leak_eq7(params: PlantParams) -> None:
    # eq 7-8: d ln y/dt = -kleak*beta/Vw; with the hose node in series the time
    # constant is (Ch + Cw)/kleak. docs/model.md §6: a minute or more (Figure 26).
    plant = Plant(params)
    plant.reset(pressure_mpa=8.0)
    chunk = plant.advance(0.0, 0.0, 3000)
    C = _total_compliance(params)
    tau = C / params.wheel.leak_m3_per_s_pa
    assert tau > 60.0
    assert chunk.pressure_mpa[-1] == pytest.approx(8.0 * math.exp(-3.0 / tau), rel=1e-3)
    # inside the 5 % band for 3 s with both actuators off (Figure 26, 4-7 s)
    assert chunk.pressure_mpa[-1] > 0.95 * 8.0


def test_valve_map_dead_zone_and_saturation(params: PlantParams) -> None:
    # Figure 6b: no flow at small duty (the coil does not reach pull-in current),
    # saturation at large duty (it does not drop out between pulses).
    frac = valve_open_fraction(params, np.array([0.05, 0.5, 0.95, 1.0]))
    assert frac[0] == 0.0
    assert 0.3 < frac[1] < 0.7
    assert frac[2] == pytest.approx(frac[3], abs=1e-9)
    vmap = valve_map(params)
    assert 0.03 < vmap.dead_zone_end < 0.2
    assert 0.8 < float(vmap.inverse(1.0)) < 0.99


def test_valve_map_depends_on_the_valve_and_solver_only(params: PlantParams) -> None:
    from ehb.plant.nominal import _compute_valve_map

    # eq 6 puts no hydraulic force on the armature, so its lift per duty follows the
    # coil alone: a set with other hydraulics and another motor has the same map, bit
    # for bit, and the cache shares it; another coil gives another map
    other = params.replace(wheel={"bulk_modulus_pa": 1.1e8}, line={"tube_delay_s": 0.03},
                           motor={"resistance_ohm": 0.095},
                           pump={"displacement_m3_per_rad": 1.1e-7})
    direct = _compute_valve_map(other, 101)
    assert np.array_equal(direct.u, valve_map(params).u)
    assert np.array_equal(direct.v, valve_map(params).v)
    assert valve_map(other) is valve_map(params)
    # another coil, or other substeps (the carrier's resolution), give another map
    coil = params.replace(valve={"coil_time_constant_s": 1.5 * params.valve.coil_time_constant_s})
    fine = params.replace(solver={"substeps": 8})
    for changed in (coil, fine):
        assert not np.array_equal(valve_map(changed).u, valve_map(params).u)
        assert np.array_equal(valve_map(changed).u, _compute_valve_map(changed, 101).u)


def test_pressurising_and_release_delays(params: PlantParams) -> None:
    # Figure 7 (docs/model.md §4, §7): about 0.05 s when pressurising, 0.03 s when releasing. The
    # plant's dead times: tube + gap on the pump flow; valve pull-in, stroke and
    # tube delay on the release.
    plant = Plant(params)
    y = plant.advance(1.0, 0.0, 300).pressure_mpa
    t_press = (np.argmax(y > 0.02) + 1) * 1e-3
    assert 0.04 <= t_press <= 0.07
    plant.reset(pressure_mpa=8.0)
    y = plant.advance(0.0, 1.0, 300).pressure_mpa
    t_rel = (np.argmax(y < 8.0 * 0.995) + 1) * 1e-3
    assert 0.015 <= t_rel <= 0.04


def test_duty_latched_per_period(params: PlantParams) -> None:
    # a duty set mid-period waits for the next carrier period (20 ms) to start
    plant = Plant(params)
    plant.reset(pressure_mpa=5.0)
    plant.advance(0.0, 0.0, 5)                  # 5 ms into the first period
    x = plant.advance(0.0, 0.5, 30).valve_position
    assert np.all(x[:14] == 0.0)                # nothing until t = 20 ms
    assert x[20] > 0.0


def test_nonlinear_pv_takes_more_volume(params: PlantParams) -> None:
    soft = params.replace(wheel={"pv_nonlinear": 1})
    y_lin = Plant(params).advance(1.0, 0.0, 300).pressure_mpa
    y_soft = Plant(soft).advance(1.0, 0.0, 300).pressure_mpa
    assert y_soft[-1] < y_lin[-1]
    assert y_soft[-1] > 0.5 * y_lin[-1]


def test_pwm_out_of_range_rejected(params: PlantParams) -> None:
    plant = Plant(params)
    for bad in (-0.01, 1.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="motor_pwm"):
            plant.advance(bad, 0.0, 1)
        with pytest.raises(ValueError, match="valve_pwm"):
            plant.advance(0.0, bad, 1)
