"""Model files: identify -> write -> load is exact; bad files name their field; the CLI
writes them, and ``simulate --models`` on the default plant's file is ``gpc-dz``.

Reference values: the round trip is checked against the identification it
wrote (bit for bit); ``--models`` against ``--controller gpc-dz``, which
identifies the same bench record in memory (docs/model.md §12).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from ehb.cli import build_parser, main
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.modelfile import (
    ModelFile,
    ModelFileError,
    load_models,
    models_toml,
    write_models,
)
from ehb.params import PlantParams
from ehb.sim.controllers import identified_models, make_controller
from ehb.sim.model_file import load_plant_models


def _bits(x: np.ndarray) -> bytes:
    return np.asarray(x, dtype=float).tobytes()


def test_round_trip_is_exact_to_the_bit(tmp_path: Path, stages, model_file) -> None:
    path = write_models(tmp_path / "m.toml", model_file)
    back = load_models(path)
    assert back.provenance == model_file.provenance
    for res in stages:
        sm = back.stages[res.stage]
        assert _bits(sm.model.a) == _bits(res.model.a)
        assert _bits(sm.model.b) == _bits(res.model.b)
        assert sm.model.delay_samples == res.model.delay_samples
        assert sm.model.ts_s == res.model.ts_s
        assert res.input_map is not None and sm.input_map is not None
        assert _bits(sm.input_map.v) == _bits(res.input_map.v)
        assert _bits(sm.input_map.u) == _bits(res.input_map.u)
        assert sm.fit_percent == res.fit_percent
        assert (sm.fit_data, sm.method) == (res.fit_data, res.method)
        assert sm.n_records == len(res.records)
        assert list(sm.fit_records) == res.validation
        assert sm.coast == res.coast            # the coast gain's floats, exactly
    assert back.pressurize is not None and back.pressurize.coast is not None
    assert models_toml(back) == path.read_text()            # writing it again changes nothing


def test_one_stage_file(tmp_path: Path, stages, model_file) -> None:
    one = ModelFile({"pressurize": model_file.stages["pressurize"]}, model_file.provenance)
    back = load_models(write_models(tmp_path / "p.toml", one))
    assert set(back.stages) == {"pressurize"} and back.depressurize is None
    with pytest.raises(ValueError, match=r"no \[depressurize\] stage"):
        load_plant_models(tmp_path / "p.toml")


def test_every_truncation_is_an_error(tmp_path: Path, model_file) -> None:
    lines = models_toml(model_file).splitlines(keepends=True)
    f = tmp_path / "t.toml"
    for n in range(len(lines)):
        if not any(ln.strip() and not ln.lstrip().startswith("#") for ln in lines[n:]):
            continue                                      # only comments and blanks cut
        f.write_text("".join(lines[:n]))
        with pytest.raises(ModelFileError, match=str(f)):
            load_models(f)
    # cut inside a line: a number or array torn in two
    text = models_toml(model_file)
    for cut in (text.index("a = [") + 9, text.index("v = [") + 20):
        f.write_text(text[:cut])
        with pytest.raises(ModelFileError):
            load_models(f)


@pytest.mark.parametrize(("old", "new", "field"), [
    ('format = "ehb-models"', 'format = "other"', "format"),
    ("format_version = 1", "format_version = 2", "format_version"),
    ("ts_s = 0.01", "ts_s = 0.02", "pressurize.ts_s"),
    ("a = [-1.0]", "a = [-0.9]", "depressurize.a"),
    ("linear_input = false", "linear_input = 0", "pressurize.linear_input"),
    ("linear_input = false", "linear_input = true", "pressurize.input_map"),
    ("delay_samples = 5", "delay_samples = -5", "pressurize.delay_samples"),
    ('method = "ls"', 'method = "magic"', "pressurize.method"),
    ("v = [0.0, 0.2,", "v = [0.2,", "pressurize.input_map.u"),
    ('fit_data = "validation"', "fit_data = 3", "pressurize.fit_data"),
    ('source = "virtual', 'sauce = "virtual', "provenance.sauce"),
    ('stages = ["pressurize", "depressurize"]', 'stages = ["pressurize"]', "stages"),
    ("gain = 0.", "gain = -0.", "pressurize.coast.gain"),
    ("stops = ", "stops = -", "pressurize.coast.stops"),
    ("ratio_min = 0.", "ratio_min = 2.", "pressurize.coast.gain"),   # outside its ratios
])
def test_a_mismatched_field_is_named(tmp_path: Path, model_file, old: str, new: str,
                                     field: str) -> None:
    text = models_toml(model_file)
    assert old in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ModelFileError) as exc:
        load_models(f)
    assert f"{f}: {field} " in str(exc.value)


def test_not_a_model_file(tmp_path: Path) -> None:
    f = tmp_path / "plant.toml"
    f.write_text(PlantParams().to_toml())
    with pytest.raises(ModelFileError, match="--params"):
        load_models(f)
    with pytest.raises(ModelFileError, match="does not exist"):
        load_models(tmp_path / "none.toml")


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench")
    assert main(["identify", "--bench", "--out", str(out), "--json"]) == 0
    return out


def test_identify_writes_both_stages_from_a_record(bench_dir: Path, tmp_path: Path,
                                                   capsys) -> None:
    capsys.readouterr()
    m = tmp_path / "m.toml"
    assert main(["identify", str(bench_dir / "bench.mf4"), "--out", str(m), "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    mf = load_models(m)
    assert set(mf.stages) == set(both) == {"pressurize", "depressurize"}
    sha = hashlib.sha256((bench_dir / "bench.mf4").read_bytes()).hexdigest()
    assert mf.provenance.source == "bench.mf4" and mf.provenance.source_sha256 == sha
    assert mf.provenance.sample_rate_hz == 1000.0
    # the bench's own model file (identified in memory) and the MF4's are the same models
    bench = load_models(bench_dir / "model.toml")
    assert models_toml(ModelFile(bench.stages, mf.provenance)) == models_toml(mf)
    # --stage: one stage, and --json keeps the keys of the single-stage output
    one = tmp_path / "p.toml"
    assert main(["identify", str(bench_dir / "bench.mf4"), "--stage", "pressurize",
                 "--out", str(one), "--json"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert single == both["pressurize"]
    assert set(load_models(one).stages) == {"pressurize"}


def test_bench_straight_to_a_model_file(tmp_path: Path, capsys) -> None:
    from ehb.ident.modelfile import dataset_sha256 as _dataset_sha256

    f = tmp_path / "b.toml"
    assert main(["identify", "--bench", "--out", str(f), "--json"]) == 0
    mf = load_models(f)
    assert mf.provenance.source == "virtual bench (seed 0)"
    assert mf.provenance.source_sha256 == _dataset_sha256(run_bench(PlantParams()))
    assert [p.name for p in tmp_path.iterdir()] == ["b.toml"]      # no record, no figures


def test_a_record_with_one_stage_gives_a_one_stage_file(tmp_path: Path, capsys) -> None:
    from ehb.ident.data import Dataset, write_csv_dataset

    full = run_bench(PlantParams(), BenchSettings(seed=0))
    n = round(40.0 / full.dt_s)                  # the motor steps only: no valve steps
    part = Dataset(full.t[:n], full.motor_pwm[:n], full.valve_pwm[:n], full.pressure[:n])
    rec = write_csv_dataset(tmp_path / "motor.csv", part)
    f = tmp_path / "m.toml"
    assert main(["identify", str(rec), "--out", str(f)]) == 0
    assert "depressurize" in capsys.readouterr().err          # said what was left out
    assert set(load_models(f).stages) == {"pressurize"}
    # identified on linearised inputs: the file says so and holds no map
    g = tmp_path / "lin.toml"
    assert main(["identify", str(rec), "--stage", "pressurize", "--linear-input",
                 "--out", str(g)]) == 0
    assert load_models(g).stages["pressurize"].input_map is None


def test_identify_out_errors(bench_dir: Path, tmp_path: Path, capsys) -> None:
    rec = str(bench_dir / "bench.mf4")
    assert main(["identify", rec, "--out", str(tmp_path / "dir")]) == 2
    assert ".toml" in capsys.readouterr().err
    assert main(["identify", rec, "--out", str(tmp_path / "m.toml"), "--delay", "3"]) == 2
    assert "--stage" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())                   # nothing written


def test_simulate_models_is_gpc_dz_exactly(bench_dir: Path, tmp_path: Path, capsys) -> None:
    m = tmp_path / "m.toml"
    assert main(["identify", str(bench_dir / "bench.mf4"), "--out", str(m), "--json"]) == 0
    capsys.readouterr()
    for extra in ([], ["--maneuver", "track", "--duration", "3"]):
        assert main(["simulate", "--models", str(m), "--json", *extra]) == 0
        with_file = capsys.readouterr().out
        assert main(["simulate", "--controller", "gpc-dz", "--json", *extra]) == 0
        assert with_file == capsys.readouterr().out
    # the models themselves: the file's are the in-memory identification's, bit for bit
    mine, cached = load_plant_models(m), identified_models(PlantParams())
    assert _bits(mine.motor_model.theta) == _bits(cached.motor_model.theta)
    assert _bits(mine.valve_map.u) == _bits(cached.valve_map.u)


def test_simulate_models_errors(bench_dir: Path, capsys) -> None:
    m = str(bench_dir / "model.toml")
    assert main(["simulate", "--models", m, "--controller", "pid"]) == 2
    assert "GPC" in capsys.readouterr().err
    assert main(["simulate", "--models", str(bench_dir / "bench.csv")]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_rcp_builds_its_controller_from_the_file(bench_dir: Path, capsys) -> None:
    from ehb.cli_rcp import _controller

    m = str(bench_dir / "model.toml")
    for argv in (["rcp", "controller", "--interface", "virtual", "--channel", "x",
                  "--models", m],
                 ["rcp", "run", "--models", m]):
        ctl = _controller(build_parser().parse_args(argv), PlantParams())
        ref = make_controller("gpc-dz", PlantParams())
        assert ctl.name == ref.name == "gpc-dz"
        for k, (r, y) in enumerate([(8.0, 0.0), (8.0, 3.0), (8.0, 8.3), (2.0, 6.0)] * 3):
            assert ctl.step(k * ctl.dt_s, r, y, None) == ref.step(k * ref.dt_s, r, y, None)
    assert main(["rcp", "run", "--models", str(bench_dir / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_named_gpc_controllers_take_the_users_path(monkeypatch) -> None:
    """``gpc``/``gpc-dz``/``stgpc-dz`` (and so ``ehb reproduce``) get their models through a
    model file's text, as a user's ``--models`` does: bench record -> identification ->
    model file -> models read back (exact, so the numbers are those of the file)."""
    import ehb.ident.modelfile as mfmod
    from ehb.sim.controllers import identified_models

    seen: list[str] = []
    parse = mfmod.parse_models

    def spy(text: str, path: object = "<model file>") -> ModelFile:
        seen.append(text)
        return parse(text, path)  # type: ignore[arg-type]

    monkeypatch.setattr(mfmod, "parse_models", spy)
    identified_models.cache_clear()
    try:
        got = identified_models(PlantParams())
    finally:
        identified_models.cache_clear()
    assert len(seen) == 1 and seen[0].startswith("# ehb identified models")
    back = parse(seen[0])
    assert _bits(got.motor_model.theta) == _bits(back.stages["pressurize"].model.theta)
    assert _bits(got.valve_model.theta) == _bits(back.stages["depressurize"].model.theta)


@pytest.fixture(scope="module")
def coast_run_file():
    """The default plant's bench record with the coast runs, its pressurising stage and
    that stage as a model file (in memory)."""
    from ehb.ident.bench import COAST_RUNS
    from ehb.ident.identify import identify_depressurize, identify_pressurize
    from ehb.ident.modelfile import model_file_from_results, provenance_of

    ds = run_bench(PlantParams(), BenchSettings(seed=0, **COAST_RUNS))
    press = identify_pressurize(ds)
    prov = provenance_of(None, 1000.0, source="virtual bench (seed 0, coast runs)",
                         sha256="0" * 64)
    return ds, press, model_file_from_results([press, identify_depressurize(ds)], prov)


def test_coast_runs_give_the_coast_gain_a_schedule(tmp_path: Path, coast_run_file) -> None:
    ds, press, mf = coast_run_file
    plain = run_bench(PlantParams(), BenchSettings(seed=0))
    assert len(ds) > len(plain)                       # the coast runs follow the paper's plan
    assert _bits(ds.pressure[:len(plain) - 1]) == _bits(plain.pressure[:len(plain) - 1])
    c = press.coast
    assert c is not None and len(c.schedule_end_mpa) >= 4
    # the model over-predicts a short pulse's coast (docs/model.md §28): the gain
    # at the lowest predicted end is below the one at the runs to 8 MPa
    assert c.schedule_gain[0] < c.schedule_gain[-1]
    assert c.schedule_end_mpa[-1] >= 2.0 * c.schedule_end_mpa[0]
    back = load_models(write_models(tmp_path / "m.toml", mf))
    assert back.stages["pressurize"].coast == c             # exact, schedule and all
    models = load_plant_models(tmp_path / "m.toml")
    assert models.motor_coast_schedule == (c.schedule_end_mpa, c.schedule_gain)
    # the schedule reaches the full rise built from the file; the channel's rise
    # (the plain coast stop) keeps the one gain
    from ehb.control.coast import CoastSettings
    from ehb.sim.controllers import gpc_from_models

    rise = gpc_from_models(models, coast_stop=CoastSettings(full_rise=True)).coast_stop
    stop = gpc_from_models(models, coast_stop=True).coast_stop
    assert rise is not None and stop is not None
    low = c.schedule_end_mpa[0]
    assert rise.gain_at(low) == c.schedule_gain[0] != c.gain
    assert stop.gain_at(low) == c.gain


@pytest.mark.parametrize(("edit", "field"), [
    (lambda t: t.replace("schedule_gain = [", "schedule_gain = [9.0, ", 1),
     "pressurize.coast.schedule_gain"),                          # more gains than ends
    (lambda t: t.replace("schedule_gain = [", "schedule_gain = [-", 1),
     "pressurize.coast.schedule_gain"),                          # a gain out of range
    (lambda t: t.replace("schedule_end_mpa = [", "schedule_end_mpa = [99.0, ", 1)
     .replace("schedule_gain = [", "schedule_gain = [0.5, ", 1),
     "pressurize.coast.schedule_end_mpa"),                       # ends not increasing
    (lambda t: "\n".join(ln for ln in t.splitlines() if not ln.startswith("schedule_gain")),
     "pressurize.coast.schedule_gain"),                          # ends without gains
])
def test_a_bad_schedule_is_named(tmp_path: Path, coast_run_file, edit, field: str) -> None:
    text = models_toml(coast_run_file[2])
    f = tmp_path / "bad.toml"
    f.write_text(edit(text))
    with pytest.raises(ModelFileError) as exc:
        load_models(f)
    assert f"{f}: {field} " in str(exc.value)
    assert "delete both schedule keys" in str(exc.value) or "missing" in str(exc.value)


def test_coast_runs_flag_is_for_the_bench_only(tmp_path: Path, capsys) -> None:
    data = tmp_path / "r.csv"
    data.write_text("t,motor_pwm,valve_pwm,pressure\n0,0,0,0\n0.001,0,0,0\n")
    assert main(["identify", str(data), "--stage", "pressurize", "--coast-runs"]) == 2
    assert "--coast-runs applies to --bench only" in capsys.readouterr().err
