"""``ehb sweep``: the spec, the design, the Parquet store, resuming, and a real dask cluster.

Reference values: the Latin-hypercube property (one point per stratum, McKay,
Beckman and Conover 1979); numpy's percentiles for the summary; the rows of
``ehb simulate --json`` (the Python loop, ``ehb.cli.run_one``) for one run's
metrics; and, for the cluster and the resumed sweep, the rows of an
uninterrupted local sweep of the same spec. The multi-process tests wait on
files and process states with generous timeouts and assert on run ids and
counts only, never on wall time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ehb.cli import main
from ehb.sweep.execute import _chunks, _lock, check_spec_file
from ehb.sweep.report import binned_band
from ehb.sweep.spec import SweepSpec, param_info, parse_param
from ehb.sweep.specfile import SpecArgs, build_spec
from ehb.sweep.store import TIMING_COLUMNS, PartWriter, finished_ids, part_files, schema

EHB = [sys.executable, "-m", "ehb.cli"]
DASK = [sys.executable, "-m", "dask"]

# the integration sweep: 12 sets (some invalid: drop-out above the 0.6 pull-in),
# a 1 s step, two controllers; the GPC's identification of each set makes it
# last long enough to be killed mid-way
PARAMS = ("wheel.bulk_modulus_pa=uniform:1.0e8:2.0e8", "valve.drop_out_current=uniform:0.2:0.7")
SWEEP = ["--param", PARAMS[0], "--param", PARAMS[1], "--samples", "12", "--maneuver", "step",
         "--controller", "pid-dz", "--controller", "gpc-dz", "--duration", "1", "--seed", "3"]
N_RUNS = 24
#: the same spec as ``SWEEP``, built in this process
SWEEP_ARGS = SpecArgs(PARAMS, 12, ("step",), ("pid-dz", "gpc-dz"), 3, None, 1.0)


def _spec(*params: str, samples: int = 16, **kw: object) -> SweepSpec:
    return build_spec(SpecArgs(tuple(params), samples, ("step",), ("pid",), **kw))  # type: ignore[arg-type]


def _rows(out: Path) -> pa.Table:
    """Every row of a sweep, in spec order, without the machine-dependent columns."""
    table = pa.concat_tables([pq.read_table(p) for p in part_files(out)])
    table = table.sort_by("run_index")
    return table.drop_columns(list(TIMING_COLUMNS))


# --- the spec -----------------------------------------------------------------------------


@pytest.mark.parametrize(("text", "message"), [
    ("wheel.bulk_modulus=uniform:1e8:2e8", "did you mean wheel.bulk_modulus_pa"),
    ("wheel.bulk_modulus_pa=gauss:1e8:1e7", "unknown distribution 'gauss'"),
    ("wheel.bulk_modulus_pa=uniform:2e8:1e8", "LO (2e+08) must be below HI (1e+08)"),
    ("wheel.bulk_modulus_pa=uniform:1e8:1e8", "must be below HI"),
    ("wheel.bulk_modulus_pa=uniform:1e8", "expected uniform:LO:HI"),
    ("wheel.bulk_modulus_pa=uniform:1e5:2e8", "valid range [1e+06, 3e+09] Pa"),
    ("wheel.bulk_modulus_pa=normal:1.5e8:0", "SD must be > 0"),
    ("wheel.bulk_modulus_pa=normal:5e9:1e7", "MEAN must lie in the valid range"),
    ("wheel.bulk_modulus_pa=uniform:x:2e8", "'x' is not a number"),
    ("wheel.bulk_modulus_pa=choice:", "at least one value"),
    ("wheel.bulk_modulus_pa=list:1e8,1e8", "the values repeat"),
    ("valve.exponent=choice:0.5,1.5", "1.5 is outside the valid range"),
    ("solver.substeps=uniform:2.5:8", "whole number"),
    ("wheel.bulk_modulus_pa", "expected NAME=DIST"),
])
def test_bad_param_is_one_clear_line(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=None) as err:
        parse_param(text)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_cli_errors_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    out = str(tmp_path / "sw")
    cases = [
        (["--param", "motor.resistance=uniform:0.07:0.09", "--samples", "4"], "did you mean"),
        (["--param", "motor.resistance_ohm=uniform:0.09:0.07", "--samples", "4"], "LO"),
        (["--param", "motor.resistance_ohm=uniform:0.07:0.09"], "--samples N"),
        (["--samples", "4", "--maneuver", "nope", "--controller", "pid"], "maneuver 'nope'"),
        (["--samples", "4", "--maneuver", "step"], "at least one controller"),
        (["--spec", str(tmp_path / "missing.toml")], "does not exist"),
    ]
    for argv, message in cases:
        assert main(["sweep", *argv, "--out", out]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "sw").exists()      # nothing ran, nothing written
    (tmp_path / "file").write_text("")
    assert main(["sweep", "--samples", "2", "--maneuver", "step", "--controller", "pid",
                 "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_distributions_draw_inside_their_ranges() -> None:
    spec = _spec("wheel.bulk_modulus_pa=uniform:1e8:2e8",
                 "motor.resistance_ohm=normal:0.002:0.01",      # mostly below the 1e-3 floor
                 "solver.substeps=uniform:2:5", "valve.exponent=choice:0.8,0.9",
                 "line.tube_delay_s=list:0.01,0.02", samples=64)
    x, notes = spec.sample_values()
    info = param_info("motor.resistance_ohm")
    assert np.all((x[:, 0] >= 1e8) & (x[:, 0] <= 2e8))
    assert np.all(x[:, 1] >= info.lo) and np.count_nonzero(x[:, 1] == info.lo) > 10
    assert set(np.unique(x[:, 2])) == {2.0, 3.0, 4.0, 5.0}      # each whole number drawn
    assert set(np.unique(x[:, 3])) == {0.8, 0.9}
    clipped = np.count_nonzero(x[:, 1] == info.lo)
    assert notes == [f"motor.resistance_ohm: normal:0.002:0.01 is clipped to the valid range "
                     f"[0.001, 10] ohm ({clipped} of 64 samples clipped)"]
    runs = list(spec.runs())
    assert len(runs) == spec.n_runs == 128                        # 64 samples x 2 list values
    assert {dict(r.values)["line.tube_delay_s"] for r in runs} == {0.01, 0.02}
    assert len({r.run_id for r in runs}) == len(runs)


def test_latin_hypercube_one_point_per_stratum() -> None:
    # the defining property of a Latin hypercube (McKay, Beckman and Conover 1979)
    n = 50
    spec = _spec("wheel.bulk_modulus_pa=uniform:1e8:2e8", "pump.mech_efficiency=uniform:0.5:1",
                 samples=n)
    x, _ = spec.sample_values()
    for col, (lo, hi) in zip(x.T, [(1e8, 2e8), (0.5, 1.0)], strict=True):
        strata = np.floor((col - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))


def test_same_spec_same_runs_other_seed_other_values() -> None:
    args = ("wheel.bulk_modulus_pa=uniform:1e8:2e8", "motor.resistance_ohm=normal:0.08:0.008")
    for design in ("lhs", "sobol"):
        a, b = (list(_spec(*args, design=design).runs()) for _ in range(2))
        assert a == b
        c = list(_spec(*args, design=design, seed=1).runs())
        assert [r.values for r in c] != [r.values for r in a]
        assert {r.run_id for r in c}.isdisjoint(r.run_id for r in a)


def test_spec_file_gives_the_same_spec(tmp_path: Path) -> None:
    (tmp_path / "base.toml").write_text("[motor]\nsupply_voltage_v = 13.5\n")
    (tmp_path / "sweep.toml").write_text(
        'samples = 12\nseed = 4\nmaneuvers = ["step", "track"]\ncontrollers = ["pid"]\n'
        'duration_s = 2.0\nbase = "base.toml"\n[params]\n'
        '"wheel.bulk_modulus_pa" = "uniform:1.0e8:2.0e8"\n'
        'motor.resistance_ohm = "normal:0.08:0.008"\n')
    from_file = build_spec(SpecArgs(), str(tmp_path / "sweep.toml"))
    from_cli = build_spec(SpecArgs(("wheel.bulk_modulus_pa=uniform:1.0e8:2.0e8",
                                    "motor.resistance_ohm=normal:0.08:0.008"), 12,
                                   ("step", "track"), ("pid",), 4, None, 2.0,
                                   str(tmp_path / "base.toml")))
    assert from_file == from_cli and from_file.fingerprint == from_cli.fingerprint
    assert from_file.base.motor.supply_voltage_v == 13.5
    # flags override the file
    more = build_spec(SpecArgs(samples=20), str(tmp_path / "sweep.toml"))
    assert more.samples == 20 and more.fingerprint != from_file.fingerprint
    (tmp_path / "bad.toml").write_text("sample = 3\n")
    with pytest.raises(ValueError, match="unknown key 'sample'"):
        build_spec(SpecArgs(), str(tmp_path / "bad.toml"))


def test_invalid_set_is_recorded_not_run() -> None:
    # valve.drop_out_current must stay below valve.pull_in_current (0.6): PlantParams' check
    spec = _spec("valve.drop_out_current=uniform:0.2:0.7", samples=20)
    recorded: list[dict[str, object]] = []
    chunks = list(_chunks(spec, list(spec.runs()), 4, recorded.extend))
    x, _ = spec.sample_values()
    assert len(recorded) == np.count_nonzero(x[:, 0] >= 0.6) > 0
    assert all(r["status"] == "invalid" and "pull_in_current" in str(r["error"])
               for r in recorded)
    assert sum(len(c) for c in chunks) + len(recorded) == spec.n_runs


def test_gpc_settings_are_swept_for_the_gpc_only() -> None:
    from ehb.sim.batch import run_batch
    from ehb.sim.controllers import MOTOR_GPC

    spec = build_spec(SpecArgs(("gpc.Np=list:1,13", "gpc.Nu=choice:1,2"), 8, ("step",),
                               ("pid", "gpc-dz"), duration_s=0.5))
    recorded: list[dict[str, object]] = []
    runs = [r for c in _chunks(spec, list(spec.runs()), 100, recorded.extend) for r in c]
    # Np = 1 with Nu = 2 breaks GPCSettings' rule Nu <= Np: those sets are not run
    assert recorded and all("Nu (2) must not exceed Np (1)" in str(r["error"])
                            for r in recorded)
    assert len(runs) + len(recorded) == spec.n_runs
    for base, rs in runs:
        if rs.controller == "pid":
            assert rs.settings is None and base["settings"] is None
        else:
            assert rs.settings is not None
            assert (rs.settings.Np, rs.settings.Nu) == (base["gpc.Np"], base["gpc.Nu"])
            assert rs.settings.gamma == MOTOR_GPC.gamma              # not swept: the default
            assert json.loads(str(base["settings"]))["Np"] == base["gpc.Np"]
    gpc_run = next(rs for _, rs in runs if rs.settings is not None)
    assert run_batch([gpc_run])[0].status == "ok"
    with pytest.raises(ValueError, match="did you mean gpc.Np"):
        parse_param("gpc.np=list:8")


# --- the store ----------------------------------------------------------------------------


def test_parts_are_whole_and_numbered_on(tmp_path: Path) -> None:
    sch = schema(["wheel.bulk_modulus_pa"])
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / ".part-000000.parquet.abc.tmp").write_bytes(b"half a part")
    w = PartWriter(tmp_path, sch, part_runs=2)
    assert not list((tmp_path / "parts").glob("*.tmp"))          # a killed write is dropped
    w.add([{"run_id": "a", "run_index": 0, "status": "ok"}])
    assert part_files(tmp_path) == []
    w.add([{"run_id": "b", "run_index": 1, "status": "ok"}])
    w.add([{"run_id": "c", "run_index": 2, "status": "ok"}])
    w.flush()
    w2 = PartWriter(tmp_path, sch, part_runs=2)
    w2.add([{"run_id": "d", "run_index": 3, "status": "ok"}])
    w2.flush()
    assert [p.name for p in part_files(tmp_path)] == [
        "part-000000.parquet", "part-000001.parquet", "part-000002.parquet"]
    assert finished_ids(tmp_path) == {"a", "b", "c", "d"}


def test_other_spec_or_second_sweep_is_refused(tmp_path: Path) -> None:
    check_spec_file(_spec(samples=2), tmp_path)
    check_spec_file(_spec(samples=2), tmp_path)                   # the same: resumes
    with pytest.raises(ValueError, match="holds another sweep"):
        check_spec_file(_spec(samples=3), tmp_path)
    fd = _lock(tmp_path)
    try:
        with pytest.raises(ValueError, match="another sweep is writing"):
            _lock(tmp_path)
    finally:
        os.close(fd)


def test_binned_band_per_distinct_value() -> None:
    x = np.repeat([1.0, 2.0, 3.0], 21)
    y = np.arange(x.size, dtype=float)
    xc, med, lo, hi = binned_band(x, y)
    assert list(xc) == [1.0, 2.0, 3.0]
    for i in range(3):
        g = y[21 * i: 21 * (i + 1)]
        assert (med[i], lo[i], hi[i]) == tuple(np.percentile(g, [50, 5, 95]))


# --- whole sweeps in other processes: killed and resumed, on a dask cluster ----------------


def _wait_for(cond, what: str, proc: subprocess.Popen[bytes] | None = None,  # type: ignore[no-untyped-def]
              timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended ({proc.returncode}) before {what}")
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object]]:
    """A local sweep killed (SIGKILL, its workers too) once its first part is written,
    then started again with the same command; its folder and the summary it printed."""
    out = tmp_path_factory.mktemp("resumed") / "sw"
    argv = [*EHB, "sweep", *SWEEP, "--out", str(out), "--workers", "1", "--chunk-runs", "2",
            "--part-runs", "2", "--quiet", "--no-report"]
    proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: part_files(out), "the first part file", proc)
    finally:
        _kill_group(proc)
    done = finished_ids(out)
    assert 0 < len(done) < N_RUNS, "the sweep should have been killed mid-way"
    assert main(argv[len(EHB):]) == 0                     # the same command again
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_runs"] == len(done)
    assert summary["computed_runs"] == N_RUNS - len(done)
    return out, summary


@pytest.mark.slow
def test_killed_sweep_resumes_every_run_once(resumed: tuple[Path, dict[str, object]]) -> None:
    out, summary = resumed
    rows = _rows(out)
    ids = rows.column("run_id").to_pylist()
    spec_ids = [r.run_id for r in build_spec(SWEEP_ARGS).runs()]
    assert sorted(ids) == sorted(spec_ids) and len(set(ids)) == N_RUNS
    assert rows.column("run_index").to_pylist() == list(range(N_RUNS))
    status = rows.column("status").to_pylist()
    assert summary["runs"] == N_RUNS and summary["invalid"] == status.count("invalid") > 0
    assert summary["ok"] == status.count("ok") and summary["failed"] == 0
    # the summary's spread is numpy's percentiles of the Parquet rows
    sel = [s == "ok" and c == "gpc-dz" for s, c in
           zip(status, rows.column("controller").to_pylist(), strict=True)]
    os_mpa = np.array(rows.column("overshoot_mpa").to_pylist(), dtype=float)[sel]
    got = summary["metrics"]["gpc-dz"]["step"]["overshoot_mpa"]  # type: ignore[index]
    assert got["n"] == len(os_mpa)
    assert got["p50"] == pytest.approx(np.percentile(os_mpa, 50), rel=1e-12)
    assert got["max"] == pytest.approx(os_mpa.max(), rel=1e-12)
    # once more: nothing left to run, nothing written twice
    assert main(["sweep", *SWEEP, "--out", str(out), "--quiet", "--no-report"]) == 0
    assert json.loads((out / "summary.json").read_text())["computed_runs"] == 0
    assert _rows(out).equals(rows)


@pytest.mark.slow
def test_a_row_holds_the_metrics_of_ehb_simulate(resumed: tuple[Path, dict[str, object]]
                                                 ) -> None:
    from ehb.cli import run_one
    from ehb.sim.maneuvers import make_maneuver

    out, _ = resumed
    rows = _rows(out).to_pylist()
    row = next(r for r in rows if r["status"] == "ok" and r["controller"] == "gpc-dz")
    params = build_spec(SWEEP_ARGS).base.replace(
        wheel={"bulk_modulus_pa": row["wheel.bulk_modulus_pa"]},
        valve={"drop_out_current": row["valve.drop_out_current"]})
    _, metrics = run_one(make_maneuver("step", 1.0), "gpc-dz", params, seed=row["seed"])
    for k, v in metrics.items():
        assert row[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A real dask scheduler and two worker processes on loopback; the scheduler's
    address and the worker processes. Terminated at the end."""
    folder = tmp_path_factory.mktemp("dask")
    sched_file = folder / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []

    def start(*args: str) -> subprocess.Popen[bytes]:
        p = subprocess.Popen([*DASK, *args], cwd=folder, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(p)
        return p

    try:
        sched = start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(sched_file))
        _wait_for(sched_file.exists, "the scheduler file", sched)
        workers = [start("worker", "--scheduler-file", str(sched_file), "--host", "127.0.0.1",
                         "--nthreads", "1", "--no-dashboard") for _ in range(2)]
        address = json.loads(sched_file.read_text())["address"]
        from dask.distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                _kill_group(p)


@pytest.mark.slow
def test_cluster_sweep_gives_the_local_rows(tmp_path: Path, cluster, resumed  # type: ignore[no-untyped-def]
                                            ) -> None:
    address, _ = cluster
    out = tmp_path / "sw"
    assert main(["sweep", *SWEEP, "--out", str(out), "--scheduler", address, "--chunk-runs",
                 "4", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["workers"] == 2 and summary["computed_runs"] == N_RUNS
    assert _rows(out).equals(_rows(resumed[0]))
    html = (out / "index.html").read_text()
    assert html.count("<img src='data:image/png;base64,") == 6 * 3    # 6 metrics, 2 params
    assert len(list((out / "plots").glob("*.png"))) == 18


@pytest.mark.slow
def test_worker_killed_mid_sweep_loses_no_run(tmp_path: Path, cluster, resumed  # type: ignore[no-untyped-def]
                                              ) -> None:
    address, workers = cluster
    out = tmp_path / "sw"
    status: list[int] = []
    sweep = threading.Thread(target=lambda: status.append(main(
        ["sweep", *SWEEP, "--out", str(out), "--scheduler", address, "--chunk-runs", "2",
         "--part-runs", "2", "--quiet", "--no-report"])))
    sweep.start()
    try:
        _wait_for(lambda: bool(part_files(out)) or not sweep.is_alive(), "the first part file")
        assert sweep.is_alive(), "the sweep should still be running"
        _kill_group(workers[0])                           # its chunks are run again elsewhere
    finally:
        sweep.join(timeout=300)
    assert status == [0]
    assert json.loads((out / "summary.json").read_text())["runs"] == N_RUNS
    assert _rows(out).equals(_rows(resumed[0]))
