"""The fast paths of a sweep's per-variant work give the readable paths' numbers, bit for bit.

Each compiled or vectorised path is checked against the readable one it
replaces, on the same inputs, by the bytes of the results (so that even the
sign of a zero counts):

* the virtual bench's plan run in one compiled call, against the same plan
  stepped from Python (``run_bench(compiled=False)``), on plants and sensors
  that exercise every branch of the plan (safety limit, the "until" clock
  running out, a slower sensor with an offset, steps of zero length);
* ``StackedRecords`` against ``ehb.rls.stack_records``;
* ``find_steps`` against the scan it replaced (written out below);
* ``time_optimal_t90`` compiled against its Python loop.

Reference digests: the bench record and the identified models of the default
plan recorded with the code of commit 5322d99, before these fast paths.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.estimators import StackedRecords, stack_records
from ehb.ident.hammerstein import find_steps
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.params import PlantParams
from ehb.sim.limits import UnreachableTarget, time_optimal_t90


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return h.hexdigest()


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


SHORT = BenchSettings(motor_levels=(0.3, 1.0), valve_levels=(0.1, 1.0), prbs_runs=1,
                      prbs_s=0.5)


@pytest.mark.parametrize("case", ["default", "limit", "weak", "sensor", "no-rest"])
def test_compiled_bench_records_what_the_python_bench_records(params: PlantParams,
                                                              case: str) -> None:
    p, s = params, SHORT
    if case == "default":
        s = BenchSettings(seed=4)
    elif case == "limit":           # the safety limit cuts motor steps short
        s = BenchSettings(motor_levels=(0.5, 1.0), valve_levels=(1.0,), prbs_runs=0,
                          max_pressure_mpa=6.0)
    elif case == "weak":            # the "until" clock runs out below the target (10.6 MPa)
        p = params.replace(motor={"resistance_ohm": 0.15})
        s = BenchSettings(motor_levels=(1.0,), valve_levels=(1.0,), prbs_runs=1,
                          release_from_mpa=14.0)
    elif case == "sensor":          # held samples; an offset: readings that round to -0.0
        p = params.replace(sensor={"pressure_rate_hz": 250.0, "pressure_offset_mpa": -0.03})
    else:                           # steps of zero length are skipped
        s = BenchSettings(motor_levels=(1.0,), valve_levels=(0.5,), prbs_runs=1, rest_s=0.0)
    fast = run_bench(p, s)
    slow = run_bench(p, s, compiled=False)
    for name in ("t", "motor_pwm", "valve_pwm", "pressure"):
        assert _bits(getattr(fast, name)) == _bits(getattr(slow, name)), name


def test_both_benches_refuse_a_bad_plan_alike(params: PlantParams) -> None:
    bad_duty = BenchSettings(motor_levels=(1.0,), valve_levels=(1.0,), prbs_level=1.5)
    empty = BenchSettings(motor_levels=(1.0,), valve_levels=(1.0,), prbs_runs=0, rest_s=0.0,
                          step_s=0.0, release_s=0.0, release_from_mpa=0.0)
    for compiled in (True, False):
        with pytest.raises(ValueError, match=r"valve_pwm must be a duty in \[0, 1\], got 1.5"):
            run_bench(params, bad_duty, compiled=compiled)
        with pytest.raises(ValueError, match="runs no tick"):
            run_bench(params, empty, compiled=compiled)


def test_default_bench_and_its_models_are_those_before_the_fast_paths(
        params: PlantParams) -> None:
    # digests recorded with the code of commit 5322d99 (run_bench stepped from
    # Python, the per-record regressors of ehb.rls, the scanning find_steps)
    ds = run_bench(params, BenchSettings(seed=0))
    assert ds.t.size == 101881
    assert _digest(ds.t, ds.motor_pwm, ds.valve_pwm, ds.pressure) == (
        "7eef06ebd99a0ef662e2f4135436c72e0dbc09119a0544ebb77716a116bfebec")
    arrays = []
    for st in (identify_pressurize(ds), identify_depressurize(ds)):
        assert st.input_map is not None
        arrays += [st.model.a, st.model.b, st.input_map.v, st.input_map.u, st.xcorr,
                   np.array([st.model.delay_samples, st.fit_percent,
                             *st.delay_errors.values()])]
    assert _digest(*arrays) == (
        "4120228297a6a6b93658808bbb120ca8925d9b49c08794f7d59485428d4e7b47")


def test_stacked_records_are_stack_records() -> None:
    rng = np.random.default_rng(7)
    recs = [(rng.normal(size=n), rng.normal(size=n)) for n in (40, 19, 63, 25)]
    stacked = StackedRecords(recs)
    for na, nb, d in [(2, 2, 0), (2, 2, 12), (1, 1, 0), (1, 1, 6), (3, 1, 2), (0, 2, 1)]:
        Phi, Y = stacked.regressors(na, nb, d)
        Phi_ref, Y_ref = stack_records(recs, na, nb, d)
        assert Phi.shape == Phi_ref.shape and Phi.flags.c_contiguous
        assert _bits(Phi) == _bits(Phi_ref) and _bits(Y) == _bits(Y_ref)
    with pytest.raises(ValueError, match="too short"):
        stacked.regressors(2, 2, 20)
    # other outputs on the same records (an output map's z): the cached input
    # columns and rows give stack_records' matrices of the new records, bit for bit
    outs = [np.exp(0.1 * y) for _, y in recs]
    other = stacked.with_outputs(outs)
    new = [(u, z) for (u, _), z in zip(recs, outs, strict=True)]
    for na, nb, d in [(2, 2, 0), (2, 2, 12), (3, 1, 2), (0, 2, 1)]:
        Phi, Y = other.regressors(na, nb, d)
        Phi_ref, Y_ref = stack_records(new, na, nb, d)
        assert _bits(Phi) == _bits(Phi_ref) and _bits(Y) == _bits(Y_ref)
    with pytest.raises(ValueError, match="one output per record"):
        stacked.with_outputs(outs[:2])


def _find_steps_scan(cmd: np.ndarray, other: np.ndarray, n_window: int
                     ) -> list[tuple[int, float]]:
    """The scan ``find_steps`` was until commit 5322d99."""
    out = []
    k = 1
    n = cmd.size
    while k < n - n_window:
        if cmd[k - 1] == 0.0 and cmd[k] > 0.0:
            seg = cmd[k:k + n_window]
            if np.all(seg == cmd[k]) and np.all(other[k - 1:k + n_window] == 0.0):
                out.append((k, float(cmd[k])))
                k += n_window
                continue
        k += 1
    return out


def test_find_steps_is_the_scan_it_replaced() -> None:
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(2, 120))
        # held levels with zeros between them, the other actuator sometimes on
        cmd = np.repeat(rng.choice([0.0, 0.0, 0.3, 0.5, 1.0], size=n), rng.integers(1, 6, n))
        other = np.where(rng.random(cmd.size) < 0.05, 1.0, 0.0)
        for w in (1, 2, 5, 20):
            assert find_steps(cmd, other, w) == _find_steps_scan(cmd, other, w)


def test_compiled_time_optimal_t90_is_the_python_loop(params: PlantParams) -> None:
    soft = params.replace(wheel={"bulk_modulus_pa": 1.1e8})
    for p in (params, soft):
        for target in (2.0, 8.0, 14.0):
            fast = time_optimal_t90(p, target)
            assert fast.hex() == time_optimal_t90(p, target, compiled=False).hex()
    # recorded with the code of commit 5322d99
    assert time_optimal_t90(params, 8.0).hex() == "0x1.d2f1a9fbe76cfp-3"
    for compiled in (True, False):
        with pytest.raises(UnreachableTarget, match="within 10 s"):
            time_optimal_t90(params, 500.0, compiled=compiled)
