"""Reading bench records (CSV, MF4, MAT v5 and v7.3) and refusing bad ones clearly."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from scipy.io import savemat

from ehb.cli import main
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.data import DataError, Dataset, read_dataset, write_csv_dataset, write_mf4_dataset


@pytest.fixture(scope="module")
def record() -> Dataset:
    # a short bench run: a few motor and valve steps
    s = BenchSettings(motor_levels=(0.3, 0.5, 0.7, 0.9, 1.0, 0.6), valve_levels=(0.1, 0.5, 1.0))
    return run_bench(settings=s)


def _same(a: Dataset, b: Dataset) -> None:
    for name in ("t", "motor_pwm", "valve_pwm", "pressure"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-7, atol=1e-9)


def test_csv_round_trip(tmp_path, record: Dataset) -> None:
    _same(read_dataset(write_csv_dataset(tmp_path / "r.csv", record)), record)


def test_mf4_round_trip(tmp_path, record: Dataset) -> None:
    _same(read_dataset(write_mf4_dataset(tmp_path / "r.mf4", record)), record)


def test_mat_v5_plain_and_controldesk_struct(tmp_path, record: Dataset) -> None:
    plain = tmp_path / "plain.mat"
    savemat(plain, {"t": record.t, "motor_pwm": record.motor_pwm,
                    "valve_pwm": record.valve_pwm, "pressure": record.pressure})
    _same(read_dataset(plain), record)
    # a ControlDesk recording struct: X(1).Data time, Y(k).Name / Y(k).Data signals
    rec = {"X": np.array([{"Data": record.t}], dtype=object),
           "Y": np.array([{"Name": "Model/p_wheel", "Data": record.pressure},
                          {"Name": "Model/pwm_m", "Data": record.motor_pwm},
                          {"Name": "Model/pwm_v", "Data": record.valve_pwm}], dtype=object)}
    struct = tmp_path / "cd.mat"
    savemat(struct, {"rec": rec})
    ds = read_dataset(struct, {"pressure": "Model/p_wheel", "motor_pwm": "Model/pwm_m",
                               "valve_pwm": "Model/pwm_v"})
    _same(ds, record)


def test_mat_v73_plain(tmp_path, record: Dataset) -> None:
    path = tmp_path / "v73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        for name in ("t", "motor_pwm", "valve_pwm", "pressure"):
            f[name] = getattr(record, name)[None, :]       # MATLAB stores row vectors
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: ehb tests".ljust(116))
    _same(read_dataset(path), record)


def test_mat_v73_controldesk_struct(tmp_path, record: Dataset) -> None:
    # v7.3 keeps struct-array fields as arrays of object references into #refs#
    path = tmp_path / "cd73.mat"
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        ref_dtype = h5py.special_dtype(ref=h5py.Reference)

        def ref_to(name: str, data: np.ndarray) -> h5py.Reference:
            refs[name] = data
            return refs[name].ref

        def text(s: str) -> np.ndarray:
            return np.array([[ord(c)] for c in s], dtype=np.uint16)

        rec = f.create_group("rec")
        x = rec.create_group("X")
        x.create_dataset("Data", (1, 1), dtype=ref_dtype)[0, 0] = ref_to("t", record.t[None, :])
        y = rec.create_group("Y")
        names = y.create_dataset("Name", (3, 1), dtype=ref_dtype)
        datas = y.create_dataset("Data", (3, 1), dtype=ref_dtype)
        for k, (nm, arr) in enumerate([("p_wheel", record.pressure), ("pwm_m", record.motor_pwm),
                                       ("pwm_v", record.valve_pwm)]):
            names[k, 0] = ref_to(f"n{k}", text(nm))
            datas[k, 0] = ref_to(f"d{k}", arr[None, :])
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: ehb tests".ljust(116))
    ds = read_dataset(path, {"pressure": "p_wheel", "motor_pwm": "pwm_m", "valve_pwm": "pwm_v"})
    _same(ds, record)


def _write(tmp_path, text: str):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


HEADER = "t,motor_pwm,valve_pwm,pressure\n"
GOOD_ROWS = "".join(f"{k * 0.001},0.5,0,{k * 0.01}\n" for k in range(20))


@pytest.mark.parametrize("text, words", [
    ("", ["empty"]),
    (HEADER, ["no data rows"]),
    ("t,motor_pwm,pressure\n" + "0,0,0\n" * 20, ["valve_pwm", "--map"]),
    (HEADER + GOOD_ROWS.replace("0.5,0,0.05", "0.5,0,nan"),
     ["pressure", "finite", "sample 5", "line 7"]),
    (HEADER + GOOD_ROWS.replace("0.005,", "0.003,"), ["does not increase", "sample 5", "line 7"]),
    (HEADER + GOOD_ROWS.replace("0.007,", "0.0075,"), ["irregular sampling"]),
    (HEADER + GOOD_ROWS.replace(",0.5,", ",50,"), ["motor_pwm", "percent"]),
    (HEADER + "".join(f"{k * 0.001},0.5,0,{k * 1e6}\n" for k in range(20)), ["in Pa"]),
    (HEADER + GOOD_ROWS.replace("0.5,0,0.03", "0.5,0,abc"), ["line 5", "not a number"]),
])
def test_bad_csv_names_the_problem(tmp_path, text: str, words: list[str]) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(DataError) as exc:
        read_dataset(p)
    msg = str(exc.value)
    assert str(p) in msg or "empty" in msg
    for w in words:
        assert w in msg, msg


def test_identify_cli_json_keys(tmp_path, record: Dataset, capsys) -> None:
    f = write_csv_dataset(tmp_path / "r.csv", record)
    assert main(["identify", str(f), "--stage", "pressurize", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"a", "b", "delay_samples", "ts_s", "fit_percent", "poles", "static_gain"} <= set(out)
    assert len(out["a"]) == 2 and len(out["b"]) == 2
    assert main(["identify", str(f), "--stage", "depressurize", "--json", "--delay", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["delay_samples"] == 1 and out["ts_s"] == 0.02 and len(out["b"]) == 1


def test_identify_cli_bad_file_exit_2_writes_nothing(tmp_path, capsys) -> None:
    p = _write(tmp_path, HEADER + GOOD_ROWS.replace("0.005,", "0.003,"))
    before = sorted(tmp_path.iterdir())
    assert main(["identify", str(p), "--stage", "pressurize"]) == 2
    assert "does not increase" in capsys.readouterr().err
    assert sorted(tmp_path.iterdir()) == before
    assert main(["identify", str(p)]) == 2
    assert "--stage" in capsys.readouterr().err


def test_identify_bench_cli(tmp_path, capsys) -> None:
    out = tmp_path / "bench"
    assert main(["identify", "--bench", "--json", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"pressurize", "depressurize"}
    assert {"poles", "static_gain", "fit_percent"} <= set(res["pressurize"])
    for name in ("bench.csv", "bench.mf4", "fig8-pressurize-fit.png", "identified.json"):
        assert (out / name).stat().st_size > 0
    # the MF4 the bench wrote is readable by ehb identify
    assert main(["identify", str(out / "bench.mf4"), "--stage", "depressurize"]) == 0
