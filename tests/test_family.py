"""The family of plants: presets, laws, seeds kept apart, parameter checks always pass.

Reference values: Walther's equation must pass through the two DOT 4 points it
was fitted to and stay within FMVSS 116's viscosity limits (at most 1800
mm^2/s at -40 deg C, at least 1.5 at 100 deg C); the orifice rescale must keep
eq 6's flow at 8 MPa; ``nominal`` must be the default plant itself.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehb.cli import main
from ehb.params import PlantParams
from ehb.plant.family import (
    FAMILIES,
    P_ORIFICE_REF_PA,
    VISCOSITY_POINTS,
    FamilySpec,
    bulk_modulus_ratio,
    sample,
    variant,
    viscosity_mm2_s,
    viscosity_ratio,
)


def test_nominal_is_the_default_plant() -> None:
    for split in ("design", "eval"):
        assert all(v.params == PlantParams() for v in sample("nominal", 3, split=split))


@settings(max_examples=60, deadline=None)
@given(index=st.integers(0, 10**9), split=st.sampled_from(["design", "eval"]))
def test_every_wide_variant_passes_the_parameter_checks(index: int, split: str) -> None:
    v = variant("wide", index, split)
    # rebuilding every section through its own checks raises if any value is out of range
    again = PlantParams()._with({s.name: dataclasses.asdict(getattr(v.params, s.name))
                                 for s in dataclasses.fields(PlantParams)}, source="test")
    assert again == v.params
    for name, (lo, hi), _ in FAMILIES["wide"].ranges():
        assert lo <= v.draws[name] <= hi, name


def test_variant_files_load_back_exactly(tmp_path: Path, capsys) -> None:
    f = tmp_path / "v.toml"
    assert main(["params", "--family", "wide", "--sample", "7", "--write", str(f)]) == 0
    assert PlantParams.from_toml(f) == variant("wide", 7, split="eval").params
    assert "variant 7 of the 'wide' family, 'eval' split" in f.read_text()
    g = tmp_path / "d.toml"
    assert main(["params", "--family", "wide", "--sample", "7", "--split", "design",
                 "--write", str(g)]) == 0
    assert PlantParams.from_toml(g) == variant("wide", 7, split="design").params
    assert PlantParams.from_toml(g) != PlantParams.from_toml(f)


@pytest.mark.parametrize(("argv", "words"), [
    (["--family", "narrow"], ["invalid choice", "wide"]),
    (["--family", "wide", "--sample", "-1"], ["whole number >= 0"]),
    (["--sample", "3"], ["--family"]),
    (["--family", "wide", "--params", "x.toml"], ["either --params or --family"]),
])
def test_params_family_errors(argv: list[str], words: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["params", *argv]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_design_and_eval_seeds_never_meet() -> None:
    design = {tuple(v.draws.values()) for v in sample("wide", 40, split="design")}
    evaluation = {tuple(v.draws.values()) for v in sample("wide", 40, split="eval")}
    assert len(design) == len(evaluation) == 40
    assert not design & evaluation
    assert variant("wide", 5, "eval").params == sample("wide", 6, split="eval")[5].params
    with pytest.raises(ValueError, match="'design'.*'eval'"):
        sample("wide", 2, split="test")


def test_wide_spans_its_ranges_and_both_structures() -> None:
    vs = sample("wide", 200, split="design")
    for name, (lo, hi), _ in FAMILIES["wide"].ranges():
        got = [v.draws[name] for v in vs]
        assert min(got) < lo + 0.05 * (hi - lo) and max(got) > hi - 0.05 * (hi - lo), name
    soft = sum(v.params.wheel.pv_nonlinear for v in vs)
    assert 70 < soft < 130                                # half linear, half soft P-V
    p = [v.params for v in vs]
    assert min(x.valve.exponent for x in p) < 0.52 and max(x.valve.exponent for x in p) > 0.98
    assert all(x.motor.breakaway_torque_nm >= x.motor.coulomb_friction_nm for x in p)
    assert min(x.line.tube_delay_s for x in p) < 0.017 and max(x.wheel.gap_delay_s
                                                                for x in p) > 0.043


def test_viscosity_law() -> None:
    for t_c, nu in VISCOSITY_POINTS:
        assert viscosity_mm2_s(t_c) == pytest.approx(nu, rel=1e-12)
    assert viscosity_mm2_s(-40.0) <= 1800.0 and viscosity_mm2_s(100.0) >= 1.5   # FMVSS 116
    assert viscosity_ratio(20.0) == 1.0
    temps = [-30.0, 0.0, 20.0, 50.0, 80.0]
    nus = [viscosity_mm2_s(t) for t in temps]
    assert nus == sorted(nus, reverse=True)               # thinner when warmer


def test_temperature_acts_on_lines_leaks_and_bulk_modulus() -> None:
    from ehb.plant.family import params_for

    base = variant("nominal", 0).draws                   # the default plant, at T0

    d = PlantParams()
    p = params_for({**base, "temperature_c": -30.0})
    r = viscosity_ratio(-30.0)
    assert p.line.tube_resistance_pa_s_per_m3 == pytest.approx(
        d.line.tube_resistance_pa_s_per_m3 * r, rel=1e-12)
    assert p.wheel.leak_m3_per_s_pa == pytest.approx(d.wheel.leak_m3_per_s_pa / r, rel=1e-12)
    assert bulk_modulus_ratio(20.0, 1.5e8) == 1.0
    assert 1.0 < bulk_modulus_ratio(-30.0, 1.5e8) < 1.03      # the fluid is the stiff part
    assert 0.95 < bulk_modulus_ratio(80.0, 1.5e8) < 1.0


def test_orifice_rescale_keeps_the_flow_at_the_reference_pressure() -> None:
    from ehb.plant.family import params_for

    d = PlantParams().valve
    base = variant("nominal", 0).draws
    for theta in (0.5, 0.75, 1.0):
        v = params_for({**base, "orifice_exponent": theta, "orifice_flow_scale": 1.2}).valve
        q = v.discharge_coeff * v.orifice_area_m2 * P_ORIFICE_REF_PA ** v.exponent   # eq 6
        q0 = d.discharge_coeff * d.orifice_area_m2 * P_ORIFICE_REF_PA ** d.exponent
        assert q == pytest.approx(1.2 * q0, rel=1e-12)


def test_spec_checks_itself() -> None:
    with pytest.raises(ValueError, match="orifice_exponent"):
        FamilySpec(orifice_exponent=(0.4, 1.0))
    with pytest.raises(ValueError, match="supply_voltage_v"):
        FamilySpec(supply_voltage_v=(14.0, 12.0))
    with pytest.raises(ValueError, match="pv_soft_probability"):
        FamilySpec(pv_soft_probability=math.nan)
