"""``ehb sweep --models FILE [--controller-file FILE]``: one calibration on every set.

Reference values: ``ehb simulate --models FILE`` (``ehb.cli_simulate.run_one`` with
the file's models, the Python loop) on the same parameter set, for the metrics
of a calibrated run; the sweep's own runs without ``--models`` for the plant the
file was identified on (``identified_models`` writes and reads the same model
file, so the two calibrations are the same to the bit).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from ehb.cli import main
from ehb.ident.modelfile import ModelFile, sha256_of, write_models
from ehb.params import PlantParams
from ehb.sim.batch import Calibration, RunSpec, run_batch
from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC
from ehb.sim.model_file import load_plant_models
from ehb.sweep.execute import _chunks
from ehb.sweep.specfile import SpecArgs, build_spec

#: a unit other than the one the model file was identified on: softer hose, hotter motor
VARIANT = PlantParams().replace(wheel={"bulk_modulus_pa": 1.2e8},
                                motor={"resistance_ohm": 0.092})


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, model_file: ModelFile) -> tuple[Path, Path]:
    """The default plant's model file, and a controller file designed on it (by hand:
    other horizons and weights than the defaults, so their use shows)."""
    from ehb.design.file import ControllerDesign, write_design

    d = tmp_path_factory.mktemp("models")
    models = write_models(d / "unit.toml", model_file)
    design = ControllerDesign(dataclasses.replace(MOTOR_GPC, Np=8, gamma=4.0),
                              dataclasses.replace(VALVE_GPC, Np=3), str(models),
                              sha256_of(models), 1.0)
    return models, write_design(d / "unit-ctrl.toml", design)


def _metrics(spec: RunSpec) -> dict[str, object]:
    res = run_batch([spec])[0]
    assert res.ok, res.error
    return res.metrics


def _same(got: dict[str, object], expected: dict[str, object]) -> None:
    """The compiled loop's metrics against the Python loop's (equal to 1e-9, as
    ``tests/test_compiled_loop.py`` holds the two loops)."""
    assert set(got) == set(expected)
    for k, v in expected.items():
        assert (got[k] is None) if v is None else got[k] == pytest.approx(v, abs=1e-9), k


def test_calibration_of_the_plant_itself_gives_its_own_runs(files: tuple[Path, Path]) -> None:
    cal = Calibration(load_plant_models(files[0]))
    for maneuver in ("step", "track"):
        own = _metrics(RunSpec(PlantParams(), maneuver, "gpc-dz", duration_s=2.0))
        calibrated = _metrics(RunSpec(PlantParams(), maneuver, "gpc-dz", duration_s=2.0,
                                      calibration=cal))
        assert calibrated == own


def test_calibrated_run_is_ehb_simulate_with_models(files: tuple[Path, Path]) -> None:
    from ehb.cli_simulate import run_one
    from ehb.sim.maneuvers import make_maneuver

    pm = load_plant_models(files[0])
    man = make_maneuver("track", 3.0)
    for name in ("gpc", "gpc-dz"):
        calibrated = _metrics(RunSpec(VARIANT, "track", name, duration_s=3.0,
                                      calibration=Calibration(pm)))
        _, expected = run_one(man, name, VARIANT, models=pm)
        _same(calibrated, expected)
        # the variant's own identification gives another controller, so other numbers
        own = _metrics(RunSpec(VARIANT, "track", name, duration_s=3.0))
        assert own["rms_error_mpa"] != calibrated["rms_error_mpa"]


def test_controller_file_settings_reach_both_channels(files: tuple[Path, Path]) -> None:
    from ehb.cli_simulate import run_one
    from ehb.design.file import load_design
    from ehb.sim.maneuvers import make_maneuver

    models, ctrl = files
    pm = load_plant_models(models)
    d = load_design(ctrl)
    # `track` holds, rises and releases: the motor's and the valve's settings both act
    man = make_maneuver("track", 4.0)
    spec = build_spec(SpecArgs((), 1, ("track",), ("gpc-dz",), duration_s=4.0,
                               models=str(models), controller_file=str(ctrl)))
    assert spec.models is not None
    cal = spec.models.calibration
    assert (cal.motor, cal.valve) == (d.motor, d.valve)
    [[(_, run)]] = list(_chunks(spec, list(spec.runs()), 10, lambda rows: None))
    assert run.calibration is cal
    got = _metrics(run)
    _, expected = run_one(man, "gpc-dz", PlantParams(), models=pm, motor_gpc=d.motor,
                          valve_gpc=d.valve)
    _same(got, expected)
    # either channel's settings left out gives other numbers
    for motor, valve in ((None, d.valve), (d.motor, None)):
        _, other = run_one(man, "gpc-dz", PlantParams(), models=pm, motor_gpc=motor,
                           valve_gpc=valve)
        assert other["rms_error_mpa"] != got["rms_error_mpa"]
    # a swept horizon goes over the controller file's motor settings, not the defaults
    swept = build_spec(SpecArgs(("gpc.Np=list:5",), 1, ("track",), ("gpc-dz",), duration_s=4.0,
                                models=str(models), controller_file=str(ctrl)))
    [[(_, run5)]] = list(_chunks(swept, list(swept.runs()), 10, lambda rows: None))
    assert run5.settings == dataclasses.replace(d.motor, Np=5)
    _, expected5 = run_one(man, "gpc-dz", PlantParams(), models=pm,
                           motor_gpc=dataclasses.replace(d.motor, Np=5), valve_gpc=d.valve)
    _same(_metrics(run5), expected5)


def test_one_batch_shares_only_what_is_the_same(files: tuple[Path, Path]) -> None:
    # packed controllers of a calibration and the schedules of reference maneuvers are
    # shared across the sets of one run_batch: every run must give what it gives alone,
    # with two calibrations, settings swept and another plant tick in the same batch
    models, ctrl = files
    plain = Calibration(load_plant_models(models))
    tuned = build_spec(SpecArgs((), 1, ("step",), ("gpc-dz",), models=str(models),
                                controller_file=str(ctrl))).models
    assert tuned is not None
    fine = PlantParams().replace(solver={"plant_dt_s": 5e-4, "substeps": 2})
    np8 = dataclasses.replace(MOTOR_GPC, Np=8)
    specs = [RunSpec(p, m, c, settings=st, duration_s=1.5, calibration=cal)
             for p in (PlantParams(), VARIANT, fine) for m in ("step", "track")
             for c, st, cal in (("pid-dz", None, None), ("gpc-dz", None, plain),
                                ("gpc-dz", np8, plain), ("gpc-dz", None, tuned.calibration))]
    together = run_batch(specs)
    for spec, res in zip(specs, together, strict=True):
        assert res.ok, res.error
        assert res.metrics == run_batch([spec])[0].metrics, spec


def test_calibrated_runs_skip_the_identification(files: tuple[Path, Path],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    import ehb.sim.controllers as controllers

    def fails(*args: object, **kw: object) -> None:
        raise RuntimeError("the bench is down")

    monkeypatch.setattr(controllers, "identified_models", fails)
    other = VARIANT.replace(wheel={"bulk_modulus_pa": 1.25e8})     # not in any cache
    cal = Calibration(load_plant_models(files[0]))
    own, calibrated = run_batch([RunSpec(other, "step", "gpc-dz", duration_s=0.5),
                                 RunSpec(other, "step", "gpc-dz", duration_s=0.5,
                                         calibration=cal)])
    assert own.status == "failed" and "identification failed" in str(own.error)
    assert calibrated.ok, calibrated.error


def test_pid_runs_and_fingerprint(files: tuple[Path, Path]) -> None:
    plain = build_spec(SpecArgs((), 1, ("step",), ("pid-dz", "gpc-dz")))
    spec = build_spec(SpecArgs((), 1, ("step",), ("pid-dz", "gpc-dz"), models=str(files[0])))
    # the sweeps of before keep their fingerprint; the model file's bytes enter it
    assert "calibration" not in plain.to_dict()
    assert spec.to_dict()["calibration"] == {"models_sha256": sha256_of(files[0])}
    assert spec.fingerprint != plain.fingerprint
    runs = [rs for c in _chunks(spec, list(spec.runs()), 10, lambda rows: None) for _, rs in c]
    assert [rs.calibration is None for rs in runs] == [True, False]   # the PID has no models


@pytest.mark.parametrize(("extra", "message"), [
    (["--controller", "pid-dz", "--models", "{m}"], "add one (--controller gpc-dz)"),
    (["--controller", "gpc-dz", "--controller-file", "{c}"], "needs --models MODEL.toml"),
    (["--controller", "gpc-dz", "--models", "{d}/missing.toml"], "does not exist"),
    (["--controller", "gpc-dz", "--models", "{c}"], "it goes to --design (ehb simulate) or "
                                                   "--controller-file (ehb sweep)"),
    (["--controller", "gpc-dz", "--models", "{d}"], "is a folder; give the FILE.toml"),
    (["--controller", "gpc-dz", "--models", ""], "--models is empty"),
    (["--controller", "gpc-dz", "--models", "{d}/other.toml", "--controller-file", "{c}"],
     "was designed on a model file with sha256"),
])
def test_bad_model_files_exit_2_with_one_line(tmp_path: Path, files: tuple[Path, Path],
                                              capsys: pytest.CaptureFixture[str],
                                              extra: list[str], message: str) -> None:
    models, ctrl = files
    # the same models with one more comment: another file (sha256) for the controller file
    other = tmp_path / "other.toml"
    other.write_text(models.read_text(encoding="utf-8") + "# edited\n", encoding="utf-8")
    argv = [a.format(m=models, c=ctrl, d=tmp_path) for a in extra]
    out = tmp_path / "sw"
    assert main(["sweep", "--samples", "1", "--maneuver", "step", *argv, "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_resuming_with_another_model_file_says_so(tmp_path: Path, files: tuple[Path, Path]
                                                  ) -> None:
    from ehb.sweep.execute import check_spec_file

    models, ctrl = files
    first = build_spec(SpecArgs((), 1, ("step",), ("gpc-dz",), models=str(models)))
    check_spec_file(first, tmp_path)
    for other in (build_spec(SpecArgs((), 1, ("step",), ("gpc-dz",))),
                  build_spec(SpecArgs((), 1, ("step",), ("gpc-dz",), models=str(models),
                                      controller_file=str(ctrl)))):
        with pytest.raises(ValueError, match=f"its GPC ran on model file sha256 "
                                             f"{sha256_of(models)[:12]}"):
            check_spec_file(other, tmp_path)
    check_spec_file(first, tmp_path)                 # the same files: it resumes


def test_spec_file_names_the_files_relative_to_itself(tmp_path: Path,
                                                      files: tuple[Path, Path]) -> None:
    models, ctrl = files
    (tmp_path / "u").mkdir()
    for f in files:
        (tmp_path / "u" / f.name).write_bytes(f.read_bytes())
    spec_file = tmp_path / "sweep.toml"
    spec_file.write_text('samples = 1\nmaneuvers = ["step"]\ncontrollers = ["gpc-dz"]\n'
                         f'models = "u/{models.name}"\ncontroller_file = "u/{ctrl.name}"\n',
                         encoding="utf-8")
    from_file = build_spec(SpecArgs(), str(spec_file))
    from_flags = build_spec(SpecArgs((), 1, ("step",), ("gpc-dz",), models=str(models),
                                     controller_file=str(ctrl)))
    assert from_file.fingerprint == from_flags.fingerprint
    assert from_file.models is not None
    assert from_file.models.models_path == str((tmp_path / "u" / models.name).resolve())


def test_cli_sweep_records_the_calibration(tmp_path: Path, files: tuple[Path, Path],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    models, ctrl = files
    out = tmp_path / "sw"
    assert main(["sweep", "--param", "wheel.bulk_modulus_pa=uniform:1.0e8:2.0e8",
                 "--samples", "2", "--maneuver", "step", "--controller", "gpc-dz",
                 "--duration", "0.5", "--models", str(models), "--controller-file", str(ctrl),
                 "--workers", "1", "--out", str(out), "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["runs"], summary["ok"]) == (2, 2)
    assert summary["calibration"] == {"models": str(models),
                                      "models_sha256": sha256_of(models),
                                      "controller_file": str(ctrl),
                                      "controller_file_sha256": sha256_of(ctrl)}
    spec_json = json.loads((out / "spec.json").read_text(encoding="utf-8"))
    assert spec_json["calibration"]["controller_file_sha256"] == sha256_of(ctrl)
    page = (out / "index.html").read_text(encoding="utf-8")
    assert f"one calibration for every set, <code>{models}</code>" in page
    assert f"settings from <code>{ctrl}</code>" in page


def test_a_spec_files_controller_file_replaced_on_the_command_line_is_noted(
        tmp_path: Path, files: tuple[Path, Path]) -> None:
    import argparse

    from ehb.cli_sweep import _dropped_files

    models, ctrl = files
    spec_file = tmp_path / "sweep.toml"
    spec_file.write_text('samples = 1\nmaneuvers = ["step"]\ncontrollers = ["gpc-dz"]\n'
                         f'models = "{models}"\ncontroller_file = "{ctrl}"\n',
                         encoding="utf-8")

    def notes(models_flag: str | None, ctrl_flag: str | None) -> list[str]:
        return _dropped_files(argparse.Namespace(spec=str(spec_file), models=models_flag,
                                                 controller_file=ctrl_flag))

    [note] = notes(str(models), None)         # the file's controller file is not used
    assert note.startswith(f"{spec_file}: controller_file = {ctrl} is not used")
    assert notes(str(models), str(ctrl)) == [] and notes(None, None) == []
    # a controller file alone on the command line keeps the spec file's model file (the
    # one it was designed on) and replaces the controller file it names: nothing to note
    assert notes(None, str(ctrl)) == []
    kept = build_spec(SpecArgs((), controller_file=str(ctrl)), str(spec_file))
    assert kept.models is not None and kept.models.models_path == str(models)
    spec = build_spec(SpecArgs((), models=str(models)), str(spec_file))
    assert spec.models is not None and spec.models.design_path is None
