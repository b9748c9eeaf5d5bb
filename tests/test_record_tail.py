"""Pressurising records that run on after the motor stops (docs/model.md §27).

References: the record spans against indices worked out by hand on a constructed
record; the built-in plant's bench record, on which the paper's records (no tail)
must still be chosen and give the same model to the bit (so Figure 8 and the
named controllers are unchanged); a `wide` family variant of the `design` split,
whose own bench record shows the pressure rising on after the motor stops, which
the tail's model must predict better than the paper's records' model.
"""

from __future__ import annotations

import numpy as np
import pytest

from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.data import Dataset
from ehb.ident.identify import (
    PRESSURIZE_TAILS_S,
    identify_pressurize,
    pressurize_records,
)
from ehb.ident.modelfile import (
    ModelFileError,
    Provenance,
    StageModel,
    model_file_from_results,
    models_toml,
    parse_models,
)
from ehb.params import PlantParams
from ehb.plant.family import variant


def test_records_run_on_after_the_motor_until_the_tail_or_the_valve_ends_them() -> None:
    # motor on at samples 10-19 then off; valve 6 opens at sample 45: with pre = 3 the
    # paper's record is [7, 21) (the last motor sample + 2, exclusive); a tail of 10 runs
    # to 31, a tail of 40 stops where the valve opens (45)
    n = 60
    m = np.zeros(n)
    m[10:20] = 0.8
    v = np.zeros(n)
    v[45:] = 0.5
    ds = Dataset(np.arange(n) * 0.01, m, v, np.linspace(0.0, 5.0, n))
    assert pressurize_records(ds, 3) == [(7, 21)]
    assert pressurize_records(ds, 3, 10) == [(7, 31)]
    assert pressurize_records(ds, 3, 40) == [(7, 45)]
    # a one-sample pulse is too short a record without a tail, and stays out with one:
    # the records of every tail pair up one to one (the tail choice judges them so)
    m[30] = 0.8
    v[45:] = 0.0
    v[28] = 0.5
    ds = Dataset(np.arange(n) * 0.01, m, v, np.linspace(0.0, 5.0, n))
    assert pressurize_records(ds, 3) == [(7, 21)]
    assert pressurize_records(ds, 3, 40) == [(7, 28)]


@pytest.fixture(scope="module")
def nominal_bench() -> Dataset:
    return run_bench(PlantParams(), BenchSettings(seed=0))


def test_the_built_in_plant_keeps_the_papers_records(nominal_bench: Dataset) -> None:
    auto = identify_pressurize(nominal_bench)
    paper = identify_pressurize(nominal_bench, tail_s=0.0)
    assert auto.tail_s == 0.0 and auto.tail_fits is not None
    assert set(auto.tail_fits) == set(PRESSURIZE_TAILS_S)
    np.testing.assert_array_equal(auto.model.theta, paper.model.theta)   # every bit
    assert auto.model.delay_samples == paper.model.delay_samples == 5     # Figure 7's 0.05 s


def _after_stop_rms(res, records) -> float:
    err = []
    for u, y in records:
        on = np.flatnonzero(u > 0.0)
        err.append(res.simulate(u)[on[-1] + 1:] - y[on[-1] + 1:])
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))


def test_a_long_delay_variant_takes_a_tail_that_predicts_what_follows_the_stop() -> None:
    # design variant 7 of `wide` (soft caliper, 33 ms tube and 34 ms pad-gap delays, a
    # 22 % heavier rotor): its pressure rises on after the motor stops, which the paper's
    # records never show
    ds = run_bench(variant("wide", 7, split="design").params, BenchSettings(seed=7))
    auto = identify_pressurize(ds)
    paper = identify_pressurize(ds, tail_s=0.0)
    assert auto.tail_s == max(PRESSURIZE_TAILS_S)
    judge = [auto.records[i] for i in auto.validation]       # the longest-tail records
    assert _after_stop_rms(auto, judge) < 0.5 * _after_stop_rms(paper, judge)
    assert auto.tail_fits[auto.tail_s] >= auto.tail_fits[0.0] + 1.0


def test_the_tail_travels_in_the_model_file_and_is_checked() -> None:
    ds = run_bench(variant("wide", 7, split="design").params, BenchSettings(seed=7))
    res = identify_pressurize(ds)
    prov = Provenance("virtual bench (seed 7)", "0" * 64, 1000.0, "2026-12-14T00:00:00Z", "test")
    text = models_toml(model_file_from_results([res], prov))
    assert f"tail_s = {res.tail_s!r}" in text
    back = parse_models(text).stages["pressurize"]
    assert back.tail_s == StageModel.from_result(res).tail_s == res.tail_s
    with pytest.raises(ModelFileError, match="tail_s"):
        parse_models(text.replace(f"tail_s = {res.tail_s!r}", "tail_s = -1.0"))
    with pytest.raises(ValueError, match="tail_s"):
        identify_pressurize(ds, tail_s=-0.1)
    assert identify_pressurize(ds, tail_s=0.015).tail_s == 0.02     # whole samples


def test_identify_cli_takes_the_tail_and_refuses_it_for_the_release(tmp_path, capsys) -> None:
    import json

    from ehb.cli import main

    bench = tmp_path / "bench"
    assert main(["identify", "--bench", "--out", str(bench)]) == 0
    data = str(bench / "bench.mf4")
    capsys.readouterr()
    assert main(["identify", data, "--stage", "pressurize", "--tail", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tail_s"] == 0.2 and out["tail_fit_percent"] is None
    assert main(["identify", data, "--stage", "pressurize", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tail_s"] == 0.0 and set(out["tail_fit_percent"]) == {"0", "0.2", "0.4"}
    assert main(["identify", data, "--stage", "depressurize", "--tail", "0.2"]) == 2
    assert "--tail applies to the pressurising records" in capsys.readouterr().err
