"""The parameter set: defaults, TOML round trip, and errors that name the parameter."""

from __future__ import annotations

import pytest

from ehb.params import MotorParams, PlantParams, ValveParams


def test_defaults_are_valid_and_documented(params: PlantParams) -> None:
    rows = params.table()
    assert len(rows) > 40
    for name, _value, unit, why in rows:
        assert unit and why, name


def test_toml_round_trip(tmp_path, params: PlantParams) -> None:
    f = tmp_path / "p.toml"
    f.write_text(params.to_toml())
    assert PlantParams.from_toml(f) == params


def test_partial_toml_keeps_other_defaults(tmp_path) -> None:
    f = tmp_path / "p.toml"
    f.write_text("[wheel]\nbulk_modulus_pa = 1.0e8\n")
    p = PlantParams.from_toml(f)
    assert p.wheel.bulk_modulus_pa == 1.0e8
    assert p.motor == MotorParams()


@pytest.mark.parametrize("text, words", [
    ("[wheel]\nbulk_modulus = 1e8\n", ["wheel.bulk_modulus", "known"]),
    ("[wheels]\nx = 1\n", ["[wheels]", "known sections"]),
    ("[motor]\nresistance_ohm = -1.0\n", ["motor.resistance_ohm", "out of range"]),
    ("[motor]\nresistance_ohm = 'big'\n", ["motor.resistance_ohm", "number"]),
    ("[solver]\nsubsteps = 2.5\n", ["solver.substeps", "whole number"]),
    ("[valve]\ndrop_out_current = 0.7\n", ["drop_out_current", "pull_in_current"]),
    ("[valve]\npwm_frequency_hz = 33.0\n", ["pwm_frequency_hz", "substeps"]),
    ("not toml = = 1", ["not valid TOML"]),
])
def test_bad_files_name_the_problem(tmp_path, text: str, words: list[str]) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError) as err:
        PlantParams.from_toml(f)
    msg = str(err.value)
    assert str(f) in msg
    for w in words:
        assert w in msg


def test_missing_file() -> None:
    with pytest.raises(ValueError, match="does not exist"):
        PlantParams.from_toml("/nonexistent/p.toml")


def test_nan_rejected() -> None:
    with pytest.raises(ValueError, match="valve.exponent"):
        ValveParams(exponent=float("nan"))


def test_replace(params: PlantParams) -> None:
    p = params.replace(wheel={"bulk_modulus_pa": 1.05e8})
    assert p.wheel.bulk_modulus_pa == 1.05e8
    assert params.wheel.bulk_modulus_pa == 1.5e8
