"""Bad input is refused with one clear line and exit status 2, never a traceback.

One test per case that issue 14 lists under "Bad input, refused cleanly"
(``ehb identify``, ``ehb simulate``, ``ehb params --write``, ``ehb rcp run``)
and the memory bound of reading a large CSV. Each test checks the exit status
and the words of the message that name the problem and the fix.
"""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.io import savemat

from ehb.cli import main
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.data import Dataset, read_dataset, write_csv_dataset, write_mf4_dataset
from ehb.io import OutputError
from ehb.rcp.mdflog import LogError, MdfLog

ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False


@pytest.fixture(scope="module")
def record() -> Dataset:
    # the virtual bench's experiment, a few steps of each actuator
    s = BenchSettings(motor_levels=(0.3, 0.5, 0.7, 0.9, 1.0, 0.6), valve_levels=(0.1, 0.5, 1.0))
    return run_bench(settings=s)


@pytest.fixture(scope="module")
def good_csv(tmp_path_factory, record: Dataset) -> Path:
    return write_csv_dataset(tmp_path_factory.mktemp("data") / "bench.csv", record)


def refused(argv: list[str], capsys, *words: str) -> str:
    """Run ``ehb argv``; require exit 2 and one error line holding ``words``."""
    try:
        code = main(argv)
    except SystemExit as exc:          # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert "error:" in line
    for w in words:
        assert w in line, line
    return line


def _mat73_header(path: Path) -> None:
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: ehb tests".ljust(116))


def _csv_with(path: Path, ds: Dataset, pressure: np.ndarray) -> Path:
    return write_csv_dataset(path, Dataset(ds.t, ds.motor_pwm, ds.valve_pwm, pressure))


# --- ehb identify ------------------------------------------------------------------------

def test_binary_file_as_csv(tmp_path, capsys) -> None:
    p = tmp_path / "x.csv"
    p.write_bytes(np.random.default_rng(0).bytes(4000) + b"\x00")
    refused(["identify", str(p), "--stage", "pressurize"], capsys, "binary", str(p))


def test_csv_not_utf8(tmp_path, capsys) -> None:
    p = tmp_path / "latin1.csv"
    p.write_bytes("t,motor_pwm,valve_pwm,pressure,Druck in bar \u00b0\n".encode("latin-1"))
    refused(["identify", str(p), "--stage", "pressurize"], capsys, "not UTF-8", "line 1",
            "save it as UTF-8")


def test_directory_as_data(tmp_path, capsys) -> None:
    refused(["identify", str(tmp_path), "--stage", "pressurize"], capsys, "is a folder")


def test_unreadable_file(tmp_path, good_csv: Path, capsys, monkeypatch) -> None:
    p = tmp_path / "locked.csv"
    p.write_bytes(good_csv.read_bytes())
    if ROOT:                       # root reads any file: refuse it the way the OS would
        real_open = Path.open

        def deny(self, *a, **k):
            if self == p:
                raise PermissionError(13, "Permission denied", str(self))
            return real_open(self, *a, **k)

        monkeypatch.setattr(Path, "open", deny)
    else:
        p.chmod(0)
    refused(["identify", str(p), "--stage", "pressurize"], capsys, "cannot read",
            "Permission denied", "permissions")


def test_negative_pressures_some(tmp_path, record: Dataset, capsys) -> None:
    # the case: readings near zero shifted to -5 MPa gave a static gain of 37, not 28.5
    p = record.pressure.copy()
    p[p < 1.0] -= 5.0
    path = _csv_with(tmp_path / "neg.csv", record, p)
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "negative", "-5 MPa",
            "line 2", "offset")


def test_negative_pressures_all(tmp_path, record: Dataset, capsys) -> None:
    path = _csv_with(tmp_path / "allneg.csv", record, -record.pressure - 0.5)
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "negative",
            f"{record.t.size} of {record.t.size} samples")


def test_negative_noise_near_zero_is_kept(record: Dataset) -> None:
    # sensor noise of 0.05 MPa around zero is a real reading, kept as it is
    p = np.where(record.pressure < 0.01, -0.05, record.pressure)
    ds = Dataset(record.t, record.motor_pwm, record.valve_pwm, p).validate()
    assert float(ds.pressure.min()) == -0.05


def test_delay_longer_than_the_records(tmp_path, capsys) -> None:
    # motor pulses of 0.2 s between valve openings: every record is 0.3 s long
    t = np.arange(0, 6.0, 0.001)
    phase = t % 0.6
    motor = np.where((phase > 0.05) & (phase < 0.25), 0.8, 0.0)
    valve = np.where(phase >= 0.3, 0.5, 0.0)
    pressure = 0.5 + np.cumsum(motor - 0.8 * valve) * 0.01
    path = tmp_path / "short.csv"
    write_csv_dataset(path, Dataset(t, motor, valve, pressure))
    refused(["identify", str(path), "--stage", "pressurize", "--linear-input", "--delay",
             "50"], capsys, "no pressurising record", "--delay 50", "smaller --delay")


def test_full_pwm_slope_not_positive(tmp_path, capsys) -> None:
    # steps at 0.4 and 0.6 whose slopes fall: extrapolated to PWM 1 the slope is negative
    t = np.arange(0, 4.0, 0.001)
    motor = np.zeros_like(t)
    motor[(t >= 0.5) & (t < 1.0)] = 0.4
    motor[(t >= 2.5) & (t < 3.0)] = 0.6
    rate = np.where(motor == 0.4, 3.0, np.where(motor == 0.6, 1.0, 0.0))
    pressure = 1.0 + np.cumsum(rate) * 0.001
    path = tmp_path / "falling.csv"
    write_csv_dataset(path, Dataset(t, motor, np.zeros_like(t), pressure))
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "full PWM", "<= 0",
            "0.4, 0.6", "--linear-input")


def test_controldesk_struct_without_name(tmp_path, record: Dataset, capsys) -> None:
    path = tmp_path / "cd.mat"
    savemat(path, {"rec": {"X": {"Data": record.t}, "Y": {"Label": "p", "Data": record.t}}})
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "Y(1)", "no Name",
            "Y(k).Name")


def test_controldesk_struct_without_data_v73(tmp_path, record: Dataset, capsys) -> None:
    path = tmp_path / "cd73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        rec = f.create_group("rec")
        rec.create_group("X")["Data"] = record.t[None, :]
        rec.create_group("Y")["Name"] = np.zeros((1, 1))
    _mat73_header(path)
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "rec.Y", "no Data")


def test_truncated_v73_mat(tmp_path, record: Dataset, capsys) -> None:
    path = tmp_path / "v73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        for name in ("t", "motor_pwm", "valve_pwm", "pressure"):
            f[name] = getattr(record, name)[None, :]
    _mat73_header(path)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "MAT v7.3",
            "truncated or damaged")


def test_mf4_channel_in_two_groups(tmp_path, record: Dataset, capsys) -> None:
    from asammdf import MDF, Signal

    path = write_mf4_dataset(tmp_path / "two.mf4", record)
    mdf = MDF(str(path))
    mdf.append([Signal(record.pressure, record.t, name="pressure", unit="MPa")])
    mdf.save(str(path), overwrite=True)
    mdf.close()
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "'pressure'",
            "2 channel groups")


def test_mf4_text_channel(tmp_path, record: Dataset, capsys) -> None:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    words = np.array([b"high"] * record.t.size)
    mdf.append([Signal(record.motor_pwm, record.t, name="motor_pwm"),
                Signal(record.valve_pwm, record.t, name="valve_pwm"),
                Signal(words, record.t, name="pressure", encoding="utf-8")])
    path = tmp_path / "text.mf4"
    mdf.save(str(path), overwrite=True)
    mdf.close()
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "'pressure'",
            "holds text", "--map pressure=CHANNEL")


def test_csv_with_bom(tmp_path, good_csv: Path, capsys) -> None:
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbf" + good_csv.read_bytes())
    refused(["identify", str(p), "--stage", "pressurize"], capsys, "byte-order mark",
            "plain CSV")


def test_csv_with_semicolons(tmp_path, good_csv: Path, capsys) -> None:
    p = tmp_path / "semi.csv"
    p.write_text(good_csv.read_text().replace(",", ";"))
    refused(["identify", str(p), "--stage", "pressurize"], capsys, "semicolons",
            "',' as separator")


@pytest.mark.parametrize("flag, value", [("--params", "p.toml"), ("--seed", "3")])
def test_bench_flags_with_a_data_file(good_csv: Path, flag: str, value: str, capsys) -> None:
    refused(["identify", str(good_csv), "--stage", "pressurize", flag, value], capsys, flag,
            "--bench only")


def test_identify_out_without_toml_suffix(good_csv: Path, capsys) -> None:
    refused(["identify", str(good_csv), "--stage", "pressurize", "--out", "somewhere"],
            capsys, "--out", ".toml")


def test_big_csv_is_read_in_chunks_with_bounded_memory(tmp_path) -> None:
    # 400 000 rows (about 8.5 MB) at 1 kHz; the reader must stay under 10x the file size
    # (issue 14 measured 4.6 GB for 10 million rows with the row-by-row reader before)
    n, period = 400_000, 2000
    pressure = np.round(np.abs(np.random.default_rng(1).normal(2.0, 0.5, period)), 6)
    rest = [f"{0.8 if j < 500 else 0:g},0,{p:.6f}" for j, p in enumerate(pressure)]
    path = tmp_path / "big.csv"
    path.write_text("t,motor_pwm,valve_pwm,pressure\n"
                    + "".join(f"{k / 1000:.3f},{rest[k % period]}\n" for k in range(n)))
    size = path.stat().st_size
    tracemalloc.start()
    try:
        got = read_dataset(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(got) == n
    np.testing.assert_array_equal(got.pressure, np.tile(pressure, n // period))
    assert peak < 10 * size, f"peak {peak / 1e6:.1f} MB for a {size / 1e6:.1f} MB file"


def test_csv_chunks_join_without_seams(tmp_path, good_csv: Path) -> None:
    from ehb.ident.csvread import read_csv_columns

    whole = read_csv_columns(good_csv)
    chunked = read_csv_columns(good_csv, chunk_rows=997)   # a prime: chunks end anywhere
    for name in whole:
        np.testing.assert_array_equal(whole[name], chunked[name])


def test_bad_cell_in_a_later_chunk_names_its_line(tmp_path) -> None:
    from ehb.ident.csvread import read_csv_columns
    from ehb.ident.data import DataError

    rows = [f"{k * 0.001},0,0,1.0" for k in range(3000)]
    rows[2500] = "2.5,0,0,1,5"
    p = tmp_path / "comma.csv"
    p.write_text("t,motor_pwm,valve_pwm,pressure\n" + "\n".join(rows) + "\n")
    with pytest.raises(DataError, match="line 2502 has 5 fields"):
        read_csv_columns(p, chunk_rows=1000)


# --- ehb simulate ------------------------------------------------------------------------

@pytest.mark.parametrize("maneuver, first", [("step", "0.1"), ("staircase", "0.5"),
                                             ("pedal-fast-apply", "0.7")])
def test_duration_before_the_first_event(maneuver: str, first: str, capsys) -> None:
    refused(["simulate", "--maneuver", maneuver, "--duration", "0.05"], capsys,
            "--duration 0.05", f"first event at {first} s", "longer --duration")


def test_weak_plant_reports_t90_optimal_as_null(tmp_path, capsys) -> None:
    import json

    # a pump that leaks far more than it delivers: valid, but 7.2 MPa is out of reach
    p = tmp_path / "weak.toml"
    p.write_text("[pump]\nleak_m3_per_s_pa = 1e-11\n")
    assert main(["simulate", "--params", str(p), "--duration", "0.3", "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["t90_optimal_s"] is None
    assert "does not reach 7.2 MPa" in m["t90_optimal_reason"]


def test_out_is_a_file(tmp_path, capsys) -> None:
    f = tmp_path / "taken"
    f.write_text("mine")
    refused(["simulate", "--duration", "0.3", "--out", str(f)], capsys, "is a file",
            "folder name")
    assert f.read_text() == "mine"


def test_out_under_a_file(tmp_path, capsys) -> None:
    f = tmp_path / "taken"
    f.write_text("mine")
    refused(["simulate", "--duration", "0.3", "--out", str(f / "run")], capsys,
            f"{f} is a file", "another folder")


def test_out_on_a_read_only_folder(tmp_path, capsys, monkeypatch) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    if ROOT:                       # root writes anywhere: fail the probe the way the OS would
        import tempfile

        real = tempfile.mkstemp

        def deny(*a, **k):
            if Path(k.get("dir", "")).resolve() == (ro / "run").resolve():
                raise PermissionError(13, "Permission denied")
            return real(*a, **k)

        monkeypatch.setattr(tempfile, "mkstemp", deny)
        (ro / "run").mkdir()
    else:
        ro.chmod(0o555)
    try:
        refused(["simulate", "--duration", "0.3", "--out", str(ro / "run")], capsys,
                "cannot write there", "Permission denied", "may write to")
    finally:
        ro.chmod(0o755)


def test_negative_seed_names_the_flag(capsys) -> None:
    refused(["simulate", "--seed", "-1"], capsys, "--seed", ">= 0", "'-1'")


# --- ehb params --write, ehb rcp run --------------------------------------------------------

def test_params_write_to_a_missing_folder(tmp_path, capsys) -> None:
    target = tmp_path / "nope" / "p.toml"
    refused(["params", "--write", str(target)], capsys, "does not exist", "create it first")
    assert not target.parent.exists()


def test_rcp_run_shorter_than_the_step(capsys) -> None:
    refused(["rcp", "run", "--duration", "0.05"], capsys, "first event at 0.1 s")


def test_rcp_log_suffix(tmp_path, capsys) -> None:
    refused(["rcp", "run", "--log", str(tmp_path / "unit.txt")], capsys, "--log", ".mf4")


def test_rcp_same_file_for_both_logs(tmp_path, capsys) -> None:
    log = str(tmp_path / "both.mf4")
    refused(["rcp", "run", "--log", log, "--controller-log", log], capsys, "--log and "
            "--controller-log", "same file")


def test_rcp_log_that_cannot_be_written(tmp_path, capsys) -> None:
    f = tmp_path / "taken"
    f.write_text("mine")
    refused(["rcp", "run", "--log", str(f / "unit.mf4")], capsys, "--log", "is a file")


def test_a_log_write_that_fails_later_is_raised_on_close(tmp_path) -> None:
    # the folder goes away during the run (a removed USB stick): close() must say so
    folder = tmp_path / "logs"
    log = MdfLog(folder / "unit.mf4", {"p": "MPa"}, "test", flush_s=3600.0)
    for k in range(10):
        log.add(k * 0.001, float(k))
    log.flush()
    (folder / "unit.mf4").unlink()
    folder.rmdir()
    folder.write_text("a file now")
    log.add(0.01, 1.0)
    with pytest.raises(LogError, match="cannot write the log"):
        log.close()


def test_output_error_is_a_value_error() -> None:
    assert issubclass(OutputError, ValueError)


def test_damaged_v5_mat_that_crashed_scipy(capsys) -> None:
    # found by fuzz/fuzz_readers.py: scipy 1.17.1's loadmat dies of SIGSEGV/SIGBUS on it
    # (or, by chance of memory, raises); either way ehb refuses it with exit 2
    path = Path(__file__).parent / "data" / "loadmat-crash-v5.mat"
    line = refused(["identify", str(path), "--stage", "pressurize"], capsys, str(path))
    assert "crashed on this file" in line or "not a readable MAT file" in line


def test_identify_bench_out_is_a_file(tmp_path, capsys) -> None:
    f = tmp_path / "taken"
    f.write_text("mine")
    refused(["identify", "--bench", "--out", str(f)], capsys, "is a file", "folder name")
    assert f.read_text() == "mine"


@pytest.mark.parametrize("content", [b"\xff\xfe[motor]\x00", None])
def test_params_file_binary_or_a_folder(tmp_path, content: bytes | None, capsys) -> None:
    p = tmp_path / "p.toml"
    if content is None:
        p.mkdir()
        words = ["cannot be read"]
    else:
        p.write_bytes(content)
        words = ["not UTF-8"]
    refused(["simulate", "--params", str(p), "--duration", "0.3"], capsys, str(p), *words)


# asammdf's half-built reader raises in its own clean-up when freed: that must not reach
# the user's stderr (under pytest it would be a PytestUnraisableExceptionWarning)
@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
def test_damaged_unfinalised_mf4_leaves_no_copy_behind(tmp_path, record: Dataset, capsys,
                                                      monkeypatch) -> None:
    # asammdf copies a file whose identification block flags it unfinalised (ASAM MDF 4.1,
    # id_unfin_flags at byte 60) into the temporary folder before parsing it; when the
    # parse then fails, its copy used to stay there, one file per refused record
    import struct
    import tempfile

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    data = bytearray(write_mf4_dataset(tmp_path / "ok.mf4", record).read_bytes())
    data[60:62] = struct.pack("<H", 1)
    path = tmp_path / "cut.mf4"
    path.write_bytes(bytes(data[:200]))
    refused(["identify", str(path), "--stage", "pressurize"], capsys, "cut.mf4",
            "not a readable MDF file")
    left = sorted(p.name for p in scratch.iterdir())
    assert not left, f"left in the temporary folder: {left}"


def test_simulate_refuses_bad_input_before_making_its_out_folder(tmp_path, capsys) -> None:
    # bad input is refused without leaving an empty --out folder that looks like a run's
    # output: a missing model file, a controller file without its model file, a reference
    # file with a maneuver, and options that only the run itself refuses
    cases = [(["--models", str(tmp_path / "none.toml")], "does not exist"),
             (["--design", str(tmp_path / "c.toml")], "needs --models"),
             (["--reference", str(tmp_path / "none.csv"), "--maneuver", "step"],
              "not both"),
             # refused in the run itself, after the folder was made: it is taken away again
             (["--brake-assist"], "needs a pedal maneuver"),
             (["--plant-fmu", str(tmp_path / "none.fmu")], "does not exist"),
             (["--track", "5"], "not pid")]
    for i, (argv, words) in enumerate(cases):
        out = tmp_path / f"run{i}"
        refused(["simulate", *argv, "--out", str(out)], capsys, words)
        assert not out.exists(), argv


@pytest.mark.parametrize(("kw", "field"), [
    ({"coast_pulses_s": (0.0,)}, "coast_pulses_s"),
    ({"coast_to_mpa": (20.0,)}, "coast_to_mpa"),
    ({"coast_to_mpa": (float("nan"),)}, "coast_to_mpa"),
    ({"coast_rest_s": 0.1}, "coast_rest_s"),
    ({"coast_repeats": 0}, "coast_repeats"),
    ({"coast_repeats": 2.5}, "coast_repeats"),
    ({"coast_pulses_s": 0.03}, "coast_pulses_s"),
])
def test_a_bad_coast_run_plan_is_named(kw: dict, field: str) -> None:
    from ehb.ident.bench import BenchSettings

    with pytest.raises(ValueError, match=f"bench {field} must"):
        BenchSettings(**kw)
