"""The command line: contracts named in the issues, and clear errors with exit 2."""

from __future__ import annotations

import json

import pytest

from ehb.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JSON_KEYS = {"overshoot_mpa", "rise_time_s", "rms_error_mpa", "max_abs_error_mpa",
             "motor_starts", "valve_switches", "energy_j"}


def test_simulate_json_has_the_contract_keys(capsys) -> None:
    assert main(["simulate", "--maneuver", "step", "--controller", "pid", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert JSON_KEYS <= set(data)
    assert 0.0 <= data["overshoot_mpa"] < 1.0


def test_dead_zone_flag(capsys) -> None:
    assert main(["simulate", "--maneuver", "track", "--dead-zone", "--json",
                 "--duration", "3"]) == 0
    dz = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--maneuver", "track", "--json", "--duration", "3"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert dz["motor_starts"] < plain["motor_starts"]


def test_out_writes_csv_png_and_metrics(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--maneuver", "staircase", "--duration", "2", "--out",
                 str(out)]) == 0
    assert (out / "plot.png").read_bytes()[:8] == PNG_MAGIC
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert header.startswith("t_s,pressure_ref_mpa,pressure_mpa")
    assert len((out / "timeseries.csv").read_text().splitlines()) == 2002
    assert JSON_KEYS <= set(json.loads((out / "metrics.json").read_text()))


def test_list(capsys) -> None:
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("step", "staircase", "ramp", "sine", "slow-apply", "slow-release", "track",
                 "pid", "pid-dz"):
        assert name in out


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--maneuver", "nope"], ["invalid choice", "staircase"]),
    (["simulate", "--controller", "lqr"], ["invalid choice", "pid-dz"]),
    (["simulate", "--target", "-3"], ["--target", "> 0"]),
    (["simulate", "--target", "50"], ["(0, 20]"]),
    (["simulate", "--maneuver", "ramp", "--target", "5"], ["step maneuver only"]),
    (["simulate", "--params", "/nonexistent.toml"], ["does not exist"]),
])
def test_bad_input_exits_2_with_a_message(argv, words, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_bad_params_file_names_the_parameter(tmp_path, capsys) -> None:
    f = tmp_path / "p.toml"
    f.write_text("[pump]\nmech_efficiency = 1.7\n")
    assert main(["simulate", "--params", str(f)]) == 2
    assert "pump.mech_efficiency" in capsys.readouterr().err


def test_params_write_and_reload(tmp_path, capsys) -> None:
    f = tmp_path / "mine.toml"
    assert main(["params", "--write", str(f)]) == 0
    assert main(["simulate", "--params", str(f), "--json", "--duration", "0.5"]) == 0
    assert main(["params", "--write", str(f)]) == 2      # no silent overwrite


def test_reproduce_one_figure(tmp_path, capsys) -> None:
    assert main(["reproduce", "--quick", "--quiet", "--figure", "19", "--out",
                 str(tmp_path / "one")]) == 0
    one = json.loads((tmp_path / "one" / "results.json").read_text())
    assert list(one["experiments"]) == ["18"]
    assert (tmp_path / "one" / "fig19.png").exists()


def test_identify_physical_writes_a_parameter_file_pmpc_runs_on(tmp_path, capsys) -> None:
    # the user's path for the physical model: bench record -> ehb identify --physical ->
    # a parameter file -> ehb simulate --controller pmpc --physical; the file loads as
    # plant parameters, and its fit replays the built-in plant's record within the
    # sensor's noise (0.02 MPa) and a little more
    from ehb.params import PlantParams

    fit = tmp_path / "fit.toml"
    # refused before any work: a bad name, a folder that does not exist, ARX-only flags
    assert main(["identify", "--bench", "--physical", str(tmp_path / "fit.txt")]) == 2
    assert "suffix .toml" in capsys.readouterr().err
    assert main(["identify", "--bench", "--physical", str(tmp_path / "no" / "fit.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["identify", "--bench", "--stage", "pressurize", "--physical",
                 str(tmp_path / "x.toml")]) == 2
    assert "--stage applies to the ARX identification" in capsys.readouterr().err
    assert main(["identify", "--bench", "--linear-input", "--physical",
                 str(tmp_path / "x.toml")]) == 2
    assert "PWM duties" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()
    assert main(["simulate", "--maneuver", "step", "--controller", "pmpc", "--predict"]) == 2
    assert "not to pmpc" in capsys.readouterr().err
    assert main(["simulate", "--maneuver", "step", "--controller", "pmpc", "--physical",
                 str(tmp_path / "missing.toml")]) == 2
    assert "--physical" in capsys.readouterr().err
    assert main(["identify", "--bench", "--physical", str(fit), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["file"] == str(fit) and summary["rms_mpa"] < 0.03
    p = PlantParams.from_toml(fit)
    assert p.sensor.pressure_offset_mpa == summary["values"]["sensor_offset_mpa"]
    assert main(["simulate", "--maneuver", "step", "--controller", "pmpc", "--physical",
                 str(fit), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["overshoot_pct"] < 3.0 and m["motor_starts"] == 1
    # --physical is the pmpc controller's model only, and takes a .toml name
    assert main(["simulate", "--maneuver", "step", "--controller", "gpc-dz", "--physical",
                 str(fit)]) == 2
    assert "add --controller pmpc" in capsys.readouterr().err
