"""The batch entry point: the metrics of ``ehb simulate --json``, per run, failures recorded.

Reference: ``ehb.cli.run_one``, what ``ehb simulate --json`` prints, run
through the Python loop; the batch must give the same dictionary (keys and
values) whichever loop it runs a spec through.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest

from ehb.cli import run_one as cli_run_one
from ehb.params import PlantParams
from ehb.sim.batch import FAILED, METRIC_KEYS, OK, RunSpec, _check_finite, run_batch
from ehb.sim.compiled import simulate_compiled
from ehb.sim.controllers import MOTOR_GPC, make_controller
from ehb.sim.maneuvers import make_maneuver


def _cli_metrics(spec: RunSpec) -> dict[str, object]:
    m = make_maneuver(spec.maneuver, spec.duration_s, spec.target_mpa)
    return cli_run_one(m, spec.controller, spec.params, spec.seed, motor_gpc=spec.settings)[1]


def test_batch_metrics_are_those_of_simulate_json(params: PlantParams) -> None:
    soft = params.replace(wheel={"bulk_modulus_pa": 1.4e8})
    nu3 = replace(MOTOR_GPC, Np=10, Nu=3)
    specs = [
        RunSpec(params, "step", "pid"),
        RunSpec(soft, "track", "gpc-dz", seed=4, duration_s=4.0),
        RunSpec(params, "pedal-fast-apply", "gpc", seed=2),
        RunSpec(params, "step", "gpc-dz", settings=nu3, duration_s=1.0),   # no twin: Python
        RunSpec(params, "staircase", "stgpc-dz", duration_s=3.0),          # no twin: Python
        RunSpec(soft, "step", "pid-dz", target_mpa=6.0, duration_s=1.0),
    ]
    results = run_batch(specs)
    assert [r.spec for r in results] == specs                             # order kept
    assert [r.engine for r in results] == ["compiled", "compiled", "compiled", "python",
                                           "python", "compiled"]
    for r in results:
        assert r.status == OK and r.error is None and r.result is None
        assert r.metrics == _cli_metrics(r.spec)
        assert set(r.metrics) <= set(METRIC_KEYS)
        assert r.plant_s == pytest.approx(r.spec.make_maneuver().duration_s)
    assert "pedal_start_s" in results[2].metrics and "t90_optimal_s" in results[0].metrics
    # the Python loop for everything gives the same numbers
    assert [r.metrics for r in run_batch(specs, compiled=False)] == [r.metrics for r in results]


def test_a_failing_run_is_recorded_and_the_batch_goes_on(params: PlantParams) -> None:
    weak = params.replace(motor={"supply_voltage_v": 6.0})
    specs = [RunSpec(params, "step", "pid", duration_s=0.5),
             RunSpec(weak, "step", "pid", target_mpa=20.0, duration_s=0.5),  # t90 unreachable
             RunSpec(params, "ramp", "pid-dz", duration_s=1.0)]
    seen: list[str] = []
    results = run_batch(specs, progress=lambda r: seen.append(r.status))
    assert [r.status for r in results] == [OK, FAILED, OK]
    assert sorted(seen) == sorted([OK, FAILED, OK])
    bad = results[1]
    assert bad.metrics == {} and bad.error is not None
    assert "does not reach 18 MPa" in bad.error and "\n" not in bad.error


def test_a_numeric_blow_up_is_an_error(params: PlantParams) -> None:
    m = make_maneuver("step", duration_s=0.2)
    r = simulate_compiled(m, make_controller("pid", params), params)
    y = r.pressure.copy()
    y[150:] = np.nan
    with pytest.raises(FloatingPointError, match=r"not finite from t = 0.15 s"):
        _check_finite(dataclasses.replace(r, pressure=y))


def test_traces_on_request(params: PlantParams) -> None:
    spec = RunSpec(params, "sine", "gpc", duration_s=2.0)
    (with_traces,) = run_batch([spec], traces=True)
    assert with_traces.result is not None and with_traces.result.t.size == 2001
    assert with_traces.result.controller == "gpc"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"maneuver": "stepp"}, "unknown maneuver 'stepp'"),
    ({"controller": "lqr"}, "unknown controller 'lqr'"),
    ({"controller": "pid", "settings": MOTOR_GPC}, "apply to the GPC controllers"),
    ({"seed": -1}, "seed must be a whole number >= 0"),
    ({"duration_s": -2.0}, "duration must lie in"),
    ({"maneuver": "track", "target_mpa": 5.0}, "--target applies to the step"),
])
def test_run_spec_checks_itself(params: PlantParams, kwargs: dict[str, object],
                                message: str) -> None:
    base: dict[str, object] = {"params": params, "maneuver": "step", "controller": "gpc"}
    with pytest.raises(ValueError, match=message):
        RunSpec(**(base | kwargs))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="not a RunSpec"):
        run_batch(["step"])  # type: ignore[list-item]
