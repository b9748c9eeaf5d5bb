"""End to end through the CLI, on a variant of the ``wide`` family: the bench record
written to MF4, identified into a model file, the GPC designed for it
(``ehb design``), and the GPC on that file, as shipped and as designed, run on the
variant.

Reference values: every step is checked against the same chain run in memory
(``run_bench`` -> ``identify_*`` -> ``gpc_from_models`` -> ``simulate``), which
must give the same models and the same metrics to the bit; the closed loop
against the variant's own time-optimal rise (full motor PWM, the physical limit).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from ehb.cli import main
from ehb.design import design
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.ident.modelfile import load_models
from ehb.params import PlantParams
from ehb.plant.family import variant
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import PlantModels, gpc_from_models
from ehb.sim.limits import time_optimal_t90

#: the evaluation variants the chain runs on (never used to choose any setting)
VARIANTS = [0, 1, 4]  # linear P-V at -1 deg C; orifice exponent 0.52; soft P-V


@pytest.mark.slow
@pytest.mark.parametrize("index", VARIANTS)
def test_bench_identify_simulate_on_a_wide_variant(index: int, tmp_path: Path,
                                                   capsys) -> None:
    v_toml, bench, m_toml = tmp_path / "variant.toml", tmp_path / "bench", tmp_path / "m.toml"
    assert main(["params", "--family", "wide", "--sample", str(index), "--split", "eval",
                 "--write", str(v_toml)]) == 0
    assert main(["identify", "--bench", "--params", str(v_toml), "--out", str(bench)]) == 0
    assert main(["identify", str(bench / "bench.mf4"), "--out", str(m_toml)]) == 0
    capsys.readouterr()
    assert main(["simulate", "--params", str(v_toml), "--models", str(m_toml), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)

    # the same chain in memory
    params = variant("wide", index, split="eval").params
    assert PlantParams.from_toml(v_toml) == params
    ds = run_bench(params, BenchSettings(seed=0))
    press, rel = identify_pressurize(ds), identify_depressurize(ds)
    mf = load_models(m_toml)
    assert mf.provenance.source_sha256 == hashlib.sha256(
        (bench / "bench.mf4").read_bytes()).hexdigest()
    for res in (press, rel):
        sm = mf.stages[res.stage]
        assert sm.model.delay_samples == res.model.delay_samples
        assert np.array_equal(sm.model.theta, res.model.theta)
    maneuver = make_maneuver("step")
    run = simulate(maneuver, gpc_from_models(PlantModels.from_stages(press, rel),
                                             dead_zone=True), params)
    mine = compute_metrics(run, maneuver).to_dict()
    assert {k: got[k] for k in mine} == json.loads(json.dumps(mine))
    assert got["t90_optimal_s"] == time_optimal_t90(params, 8.0)

    # and the loop works: it gets there, within twice the physical limit, little overshoot
    assert got["t90_s"] is not None and got["t90_s"] < 2.0 * got["t90_optimal_s"]
    assert (got["overshoot_pct"] or 0.0) < 25.0

    # ehb design on the model file, then the designed controller on the variant
    c_toml = tmp_path / "c.toml"
    assert main(["design", str(m_toml), "--out", str(c_toml), "--json"]) == 0
    chosen = json.loads(capsys.readouterr().out)["chosen"]
    assert main(["simulate", "--params", str(v_toml), "--models", str(m_toml), "--design",
                 str(c_toml), "--json"]) == 0
    got_d = json.loads(capsys.readouterr().out)
    res = design(PlantModels.from_stages(press, rel))        # the same design in memory
    assert res.best.row() == chosen
    run_d = simulate(maneuver, res.controller(), params)
    mine_d = compute_metrics(run_d, maneuver).to_dict()
    assert {k: got_d[k] for k in mine_d} == json.loads(json.dumps(mine_d))
    assert got_d["t90_s"] is not None and got_d["t90_s"] < 2.0 * got_d["t90_optimal_s"]
