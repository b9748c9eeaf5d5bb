"""The fixed-step integration: accuracy, stability, compiled vs plain, energy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant import kernel as K
from ehb.plant.continuous import rhs

#: a command sequence that exercises motor, hold and valve: (motor, valve, ticks)
PROFILE = [(1.0, 0.0, 250), (0.0, 0.0, 100), (0.45, 0.0, 200), (0.0, 0.6, 300),
           (0.0, 0.15, 200), (0.8, 0.0, 150), (0.0, 1.0, 300)]


def _run(plant: Plant, profile=PROFILE) -> np.ndarray:
    plant.reset()
    return np.concatenate([plant.advance(um, uv, n).pressure_mpa for um, uv, n in profile])


def test_fixed_step_matches_fine_step_reference(params: PlantParams) -> None:
    # Reference: the same model with 100 substeps per tick (10 us). The default
    # 4 substeps must stay within 1 % of the peak pressure everywhere.
    fine = params.replace(solver={"substeps": 100})
    y = _run(Plant(params))
    y_ref = _run(Plant(fine))
    assert np.max(np.abs(y - y_ref)) < 0.01 * np.max(y_ref)


def _no_delays(params: PlantParams) -> PlantParams:
    return params.replace(line={"tube_delay_s": 0.0}, wheel={"gap_delay_s": 0.0})


def test_pressurising_matches_solve_ivp(params: PlantParams) -> None:
    # Reference: scipy's Radau at rtol 1e-8 on the continuous equations (eqs 1-7)
    # without the transport delays (solve_ivp has none), valve closed.
    p = _no_delays(params)
    plant = Plant(p)
    chunk = plant.advance(0.8, 0.0, 1000)
    t = np.arange(1, 1001) * 1e-3
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, 0.0, 0.0], method="Radau", t_eval=t,
                    args=(0.8, 0.0, p), rtol=1e-8, atol=[1e-6, 1e-2, 1e-2], max_step=1e-3)
    assert sol.success
    y_ref = sol.y[2] * 1e-6
    assert np.max(np.abs(chunk.pressure_mpa - y_ref)) < 0.005 * y_ref[-1]
    assert np.max(np.abs(chunk.motor_speed_rad_s - sol.y[0])) < 0.01 * np.max(sol.y[0])


def test_release_matches_solve_ivp(params: PlantParams) -> None:
    # Once the armature is fully open the release is the orifice law of eq 6;
    # compare from that instant on, started from the plant's own state.
    p = _no_delays(params)
    plant = Plant(p)
    plant.reset(pressure_mpa=8.0)
    trace = PlantTrace(800)
    plant.advance_into(0.0, 1.0, 800, trace, 0)
    y, ph = trace.pressure_mpa * 1e6, trace.hose_pressure_mpa * 1e6     # Pa, as rhs
    k0 = int(np.argmax(trace.valve_position >= 1.0))
    t = np.arange(k0, 800) * 1e-3
    s0 = [0.0, ph[k0], y[k0]]
    sol = solve_ivp(rhs, (t[0], t[-1]), s0, method="Radau", t_eval=t, args=(0.0, 1.0, p),
                    rtol=1e-8, atol=[1e-6, 1e-2, 1e-2])
    assert sol.success
    err = np.abs(y[k0:] - sol.y[2]) * 1e-6
    assert np.max(err) < 0.005 * 8.0


def test_compiled_and_plain_python_agree(params: PlantParams) -> None:
    # the numba kernel and the same source run as plain Python
    if not K.HAVE_NUMBA:
        pytest.skip("numba not installed: only the plain kernel exists")
    short = [(um, uv, n // 5) for um, uv, n in PROFILE]
    y_jit = _run(Plant(params, compiled=True), short)
    y_py = _run(Plant(params, compiled=False), short)
    np.testing.assert_allclose(y_jit, y_py, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("change", [
    {"motor": {"drive_quadrants": 1}},                         # single-switch drive
    {"wheel": {"pv_nonlinear": 1}},                            # soft P-V law
    {"line": {"tube_delay_s": 0.0}, "wheel": {"gap_delay_s": 0.0}},   # no delay buffers
])
def test_compiled_and_plain_python_agree_on_every_output(change: dict) -> None:
    # every output and the energies, on the kernel's other branches
    if not K.HAVE_NUMBA:
        pytest.skip("numba not installed: only the plain kernel exists")
    p = PlantParams().replace(**change)
    short = [(um, uv, n // 5) for um, uv, n in PROFILE]
    runs = []
    for compiled in (True, False):
        plant, trace = Plant(p, compiled=compiled), PlantTrace(sum(n for *_, n in short))
        row = 0
        for um, uv, n in short:
            plant.advance_into(um, uv, n, trace, row)
            row += n
        runs.append((trace.chunk(), plant.motor_energy_j, plant.hydraulic_work_j))
    (cj, ej, wj), (cp, ep, wp) = runs
    for name in cj.__dataclass_fields__:
        np.testing.assert_allclose(getattr(cj, name), getattr(cp, name), rtol=1e-10,
                                   atol=1e-9, err_msg=name)
    assert ej == pytest.approx(ep, rel=1e-10) and wj == pytest.approx(wp, rel=1e-10)


_plants = {q: Plant(PlantParams().replace(motor={"drive_quadrants": q})) for q in (1, 2)}


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(1, 120)),
                min_size=1, max_size=25),
       st.floats(0.0, 20.0), st.sampled_from([1, 2]))
def test_any_pwm_sequence_keeps_pressure_finite_and_non_negative(
        seq: list[tuple[float, float, int]], p0: float, quadrants: int) -> None:
    plant = _plants[quadrants]
    plant.reset(pressure_mpa=p0)
    for um, uv, n in seq:
        c = plant.advance(um, uv, n)
        for arr in (c.pressure_mpa, c.hose_pressure_mpa, c.motor_speed_rad_s,
                    c.motor_current_a, c.motor_power_w, c.valve_power_w):
            assert np.all(np.isfinite(arr))
        for arr in (c.pressure_mpa, c.hose_pressure_mpa, c.motor_speed_rad_s):
            assert np.all(arr >= 0.0)
        if quadrants == 1:        # a single switch cannot reverse the current
            assert np.all(c.motor_current_a >= 0.0)
        assert np.all((c.valve_position >= 0.0) & (c.valve_position <= 1.0))


def test_energy_in_covers_hydraulic_work(params: PlantParams) -> None:
    # electrical energy in >= hydraulic work of the pump >= energy stored in the
    # compliances (the rest is lost in resistances, leakage and the valve)
    plant = Plant(params)
    plant.advance(1.0, 0.0, 400)
    stored_at_peak = plant.stored_energy_j()
    plant.advance(0.3, 0.0, 300)
    plant.advance(0.0, 0.4, 300)
    e_el, w_hyd = plant.motor_energy_j, plant.hydraulic_work_j
    assert e_el > w_hyd > stored_at_peak > 0.0
    # hand: pumping efficiency cannot exceed eta_mech (and is much lower with the
    # copper losses at high current)
    assert w_hyd / e_el < params.pump.mech_efficiency
    # stored energy 1/2 C p^2 by hand for the pressure at the end of the rise
    C = params.wheel.volume_m3 / params.wheel.bulk_modulus_pa
    plant.reset()
    chunk = plant.advance(1.0, 0.0, 400)
    y, ph = chunk.pressure_mpa[-1] * 1e6, chunk.hose_pressure_mpa[-1] * 1e6
    hand = 0.5 * C * y ** 2 + 0.5 * params.line.hose_compliance_m3_per_pa * ph ** 2
    assert plant.stored_energy_j() == pytest.approx(hand)


@settings(max_examples=200, deadline=None)
@given(w=st.floats(0.0, 400.0), V=st.floats(0.0, 14.0), load=st.floats(0.0, 0.5),
       two_q=st.booleans())
def test_motor_step_by_reciprocals_is_eq1_by_division(w: float, V: float, load: float,
                                                     two_q: bool) -> None:
    # Reference: eq 1's semi-implicit Euler step written out with the divisions
    # (docs/model.md §2); the kernel multiplies by reciprocals worked out once
    # (motor_constants, docs/model.md §8), so the two agree to rounding.
    m = PlantParams().motor
    Rm, Ce, kf, Tc, Tb, Jm, h = (m.resistance_ohm, m.emf_constant_vs, m.viscous_friction_nms,
                                 m.coulomb_friction_nm, m.breakaway_torque_nm, m.inertia_kgm2,
                                 2.5e-4)
    if two_q or V > Ce * w:
        w_ref = (Jm * w + h * (Ce * V / Rm - Tc - load)) / (Jm + h * (kf + Ce * Ce / Rm))
    else:
        w_ref = (Jm * w - h * (Tc + load)) / (Jm + h * kf)
    w_ref = max(w_ref, 0.0)
    i_ref = (V - Ce * w_ref) / Rm
    if not two_q:
        i_ref = max(i_ref, 0.0)
    got_w, _, got_i = K.motor(w, False, load, K.motor_constants(V, Rm, Ce, kf, Tc, Tb, Jm, h),
                              two_q)
    assert got_w == pytest.approx(w_ref, rel=1e-13, abs=1e-12)
    assert got_i == pytest.approx(i_ref, rel=1e-13, abs=1e-11)


@settings(max_examples=200, deadline=None)
@given(pH=st.floats(0.0, 2.0e7), y=st.floats(0.0, 2.0e7), q=st.floats(0.0, 5e-6),
       x=st.floats(0.0, 1.0), theta=st.floats(0.3, 1.0), soft=st.booleans())
def test_hydraulic_step_solves_the_backward_euler_system(pH: float, y: float, q: float,
                                                         x: float, theta: float,
                                                         soft: bool) -> None:
    # Reference: numpy.linalg.solve on the backward-Euler 2x2 system of eqs 4, 5 and
    # 7 (docs/model.md §8), the orifice's conductance with Python's pow.
    p = PlantParams()
    h = p.substep_s
    Ch, Rh = p.line.hose_compliance_m3_per_pa, p.line.hose_resistance_pa_s_per_m3
    Cw_lin = p.wheel.volume_m3 / p.wheel.bulk_modulus_pa
    Vsoft, psoft, klw = 2e-7, 1.5e6, p.wheel.leak_m3_per_s_pa
    Kv = p.valve.discharge_coeff * p.valve.orifice_area_m2
    Cw = Cw_lin + (Vsoft / psoft * np.exp(-y / psoft) if soft else 0.0)
    g = Kv * x * max(pH, 1.0) ** (theta - 1.0) if x > 0.0 else 0.0
    c = 1.0 / Rh
    A = np.array([[Ch / h + c + g, -c], [-c, Cw / h + c + klw]])
    ref = np.linalg.solve(A, [Ch / h * pH + q, Cw / h * y])
    got = K.hydraulics(pH, y, q, x, Ch / h, c, klw, 1.0 / h, Cw_lin, soft, Vsoft, 1.0 / psoft,
                       Kv, theta)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-6)


def _trace_bits(p: PlantParams, profile: list[tuple[float, float, int]], compiled: bool,
                rest: bool, monkeypatch: pytest.MonkeyPatch, p0: float = 0.0) -> bytes:
    """Every output row, the state and both delay buffers, as bytes."""
    monkeypatch.setattr(K, "REST_PATH", rest)      # read at each call by plain Python only
    plant, trace = Plant(p, compiled=compiled), PlantTrace(sum(n for *_, n in profile))
    plant.reset(pressure_mpa=p0)
    row = 0
    for um, uv, n in profile:
        plant.advance_into(um, uv, n, trace, row)
        row += n
    return trace._raw.tobytes() + plant.X.tobytes() + plant._bufq.tobytes() \
        + plant._bufx.tobytes()


#: holds long enough for both delay lines to empty, between motor and valve pulses
REST_PROFILE = [(0.0, 0.0, 300), (0.9, 0.0, 120), (0.0, 0.0, 400), (0.0, 0.4, 60),
                (0.0, 0.0, 300), (0.5, 0.0, 30), (0.0, 0.0, 5), (0.0, 1.0, 40),
                (0.0, 0.0, 500)]


@pytest.mark.parametrize("change", [
    {}, {"motor": {"drive_quadrants": 1}}, {"wheel": {"pv_nonlinear": 1}},   # soft P-V law
    {"line": {"tube_delay_s": 0.0}, "wheel": {"gap_delay_s": 0.0}},   # no delay buffers
    {"solver": {"substeps": 7}},
])
def test_rest_substeps_give_the_full_substeps_numbers_to_the_bit(
        change: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    # the kernel's rest substeps (motor stuck and off, valve closed, delay lines empty)
    # against the full substeps, which plain Python runs with REST_PATH off
    p = PlantParams().replace(**change)
    full = _trace_bits(p, REST_PROFILE, False, False, monkeypatch, 6.0)
    assert _trace_bits(p, REST_PROFILE, False, True, monkeypatch, 6.0) == full
    if K.HAVE_NUMBA:
        assert _trace_bits(p, REST_PROFILE, True, True, monkeypatch, 6.0) == full
    # the holds do reach rest: the delay lines report all-zero pushes
    plant = Plant(p)
    plant.reset(pressure_mpa=6.0)
    plant.advance(0.9, 0.0, 120)
    plant.advance(0.0, 0.0, 400)
    from ehb.plant.layout import Param, State
    assert plant.X[State.ZQ] >= plant._P[Param.NDQ] and plant.X[State.ZX] >= plant._P[Param.NDX]
    assert plant.X[State.STUCK] == 1.0 and plant.X[State.X] == 0.0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, 0.0, 0.3, 1.0]),
                          st.sampled_from([0.0, 0.0, 0.2, 1.0]), st.integers(1, 400)),
                min_size=1, max_size=12), st.floats(0.0, 15.0))
def test_rest_substeps_agree_on_any_sequence(seq: list[tuple[float, float, int]],
                                             p0: float) -> None:
    with pytest.MonkeyPatch.context() as mp:
        full = _trace_bits(PlantParams(), seq, False, False, mp, p0)
        assert _trace_bits(PlantParams(), seq, K.HAVE_NUMBA, True, mp, p0) == full
