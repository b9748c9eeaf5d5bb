"""A user's reference file as a maneuver: ``ehb simulate --reference FILE.csv``.

Reference values: the named maneuvers themselves. A file holding the knots of
``ramp`` (or the pedal knots of ``pedal-fast-apply``) must give exactly the
metrics of ``--maneuver ramp`` (``pedal-fast-apply``): the same reference,
the same loop.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ehb.cli import main
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.sim.maneuvers import make_maneuver
from ehb.sim.reference_file import ReferenceFileError, read_reference


def _csv(path: Path, header: str, t: np.ndarray, v: np.ndarray) -> Path:
    rows = zip(np.asarray(t).tolist(), np.asarray(v).tolist(), strict=True)
    path.write_text(header + "\n" + "".join(f"{a!r},{b!r}\n" for a, b in rows))
    return path


def _run(capsys, *argv: str) -> dict[str, object]:
    capsys.readouterr()
    assert main(["simulate", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_a_pressure_file_is_the_named_maneuver(tmp_path: Path, capsys) -> None:
    ramp = make_maneuver("ramp")
    f = _csv(tmp_path / "ramp.csv", "t,pressure_ref", ramp.t_knots_s, ramp.p_knots_mpa)
    got = read_reference(f, duration_s=ramp.duration_s)
    assert np.array_equal(got.reference(np.arange(0, 10, 1e-3)),
                          ramp.reference(np.arange(0, 10, 1e-3)))
    mine = _run(capsys, "--reference", str(f), "--duration", "10", "--controller", "pid-dz")
    named = _run(capsys, "--maneuver", "ramp", "--controller", "pid-dz")
    assert mine == named


def test_a_jump_is_two_rows_at_one_time(tmp_path: Path) -> None:
    step = make_maneuver("step")                 # knots (0, 0), (0.1, 0), (0.1, 8)
    f = _csv(tmp_path / "s.csv", "t_s,pressure_ref_mpa", step.t_knots_s, step.p_knots_mpa)
    m = read_reference(f, duration_s=2.0)
    t = np.array([0.0, 0.0999, 0.1, 1.0])
    assert np.array_equal(m.reference(t), step.reference(t))
    assert m.duration_s == 2.0 and m.initial_pressure_mpa == 0.0


def test_a_pedal_file_goes_through_the_pedal_chain(tmp_path: Path, capsys) -> None:
    profile, duration_s, _ = PEDAL_MANEUVERS["pedal-fast-apply"]
    f = _csv(tmp_path / "pedal.csv", "t,pedal_travel_mm", profile.t_knots_s,
             profile.travel_knots_mm)
    mine = _run(capsys, "--reference", str(f), "--controller", "gpc-dz")
    named = _run(capsys, "--maneuver", "pedal-fast-apply", "--controller", "gpc-dz")
    assert mine == named
    assert mine["pedal_start_s"] is not None         # the chain ran: the pedal was seen


def test_out_writes_the_run(tmp_path: Path, capsys) -> None:
    f = _csv(tmp_path / "r.csv", "t,pressure_ref", np.array([0.0, 0.2, 1.0]),
             np.array([0.0, 3.0, 3.0]))
    out = tmp_path / "run"
    assert main(["simulate", "--reference", str(f), "--out", str(out)]) == 0
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["maneuver"] == "file:r.csv"
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1002   # 1 s at 1 kHz


@pytest.mark.parametrize(("text", "words"), [
    ("", ["empty", "t,pressure_ref"]),
    ("time,p\n0,1\n1,2\n", ["header", "t,pedal_travel_mm"]),
    ("t,pressure_ref,pedal_travel_mm\n0,1,1\n1,2,2\n", ["both"]),
    ("t,pressure_ref\n0,1\n", ["1 data rows"]),
    ("t,pressure_ref\n0,1\n0.5,x\n", ["line 3", "'x' is not a number"]),
    ("t,pressure_ref\n0,1\n0.5\n", ["line 3 has 1 fields"]),
    ("t,pressure_ref\n0,1\n0.5,nan\n", ["line 3", "not a finite number"]),
    ("t,pressure_ref\n0,1\n0.5,2\n0.4,2\n", ["line 4", "does not increase"]),
    ("t,pressure_ref\n0,1\n0.5,2\n0.5,3\n0.5,4\n", ["three are too many"]),
    ("t,pressure_ref\n0,1\n0.5,-2\n", ["line 3", "negative"]),
    ("t,pressure_ref\n0,0\n0.5,80\n1,120\n", ["line 4", "bar"]),
    ("t,pedal_travel_mm\n0,0\n0.5,40\n", ["line 3", "25 mm"]),
    ("t,pedal_travel_mm\n0,0\n0.5,4\n0.5,5\n", ["does not increase"]),
    ("t,pressure_ref\n-1,0\n0.5,4\n", ["negative"]),
    ("t,pressure_ref\n0,0\n5000,4\n", ["in ms?"]),
])
def test_bad_files_say_where_and_how(tmp_path: Path, capsys, text: str,
                                     words: list[str]) -> None:
    f = tmp_path / "ref.csv"
    f.write_text(text)
    with pytest.raises(ReferenceFileError) as exc:
        read_reference(f)
    for w in words:
        assert w in str(exc.value)
    assert main(["simulate", "--reference", str(f)]) == 2
    assert str(f) in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "words"), [
    (["--maneuver", "ramp"], ["either --maneuver or --reference"]),
    (["--target", "5"], ["--target"]),
])
def test_reference_flag_clashes(tmp_path: Path, capsys, argv: list[str],
                                words: list[str]) -> None:
    f = _csv(tmp_path / "r.csv", "t,pressure_ref", np.array([0.0, 1.0]), np.array([0.0, 3.0]))
    assert main(["simulate", "--reference", str(f), *argv]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert main(["simulate", "--reference", str(tmp_path / "none.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
