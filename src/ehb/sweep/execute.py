"""Running a sweep: chunks of runs as dask tasks, results streamed into parts.

The client (this process) walks the spec's runs in order, skips those already
in ``DIR/parts``, and hands the rest to dask.distributed in chunks of whole
parameter sets (so the GPC's identification of a set runs once, inside
``ehb.sim.batch.run_batch``). Locally a ``LocalCluster`` of worker processes
(one thread each) is started and closed again; ``scheduler=ADDRESS`` uses an
existing cluster instead. At most a few chunks per worker thread are in
flight, so memory stays flat however many runs the sweep has; finished rows
go to a :class:`~ehb.sweep.store.PartWriter`. A worker that dies takes no run
with it: dask runs its chunk again elsewhere, and a row is only counted once
it is in a part.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from ehb.io import write_json
from ehb.sim.batch import METRIC_KEYS, RunResult, RunSpec, run_batch
from ehb.sim.controllers import is_gpc
from ehb.sim.maneuvers import make_maneuver
from ehb.sweep import CHUNK_PLANT_S, PART_RUNS
from ehb.sweep.spec import Run, SweepSpec
from ehb.sweep.store import INT_METRICS, PartWriter, finished_ids, schema

#: chunks in flight per worker thread: enough to keep each busy, few enough to keep memory flat
IN_FLIGHT_PER_THREAD = 3
INVALID = "invalid"


class SweepIncomplete(RuntimeError):
    """The sweep stopped before every run was done (the done ones are kept)."""


@dataclass(frozen=True)
class Outcome:
    """What one invocation of a sweep did.

    Attributes
    ----------
    runs : int
        Runs of the spec.
    done_before : int
        Runs already in the parts when it started (resumed).
    computed : int
        Runs recorded by this invocation (run, or found invalid).
    wall_time_s : float
        Wall time of this invocation's execution (cluster start included).
    plant_s : float
        Simulated plant time of the runs this invocation ran.
    busy_s : float
        Time the workers spent inside the runs (sum over chunks).
    workers : int
        Worker threads used.
    chunk_runs : int
        Runs per chunk (about; chunks hold whole parameter sets).
    run_wall_s : float
        Wall time from the first chunk handed out to the last one back (the
        cluster's start and the workers' warm-up left out).
    cpu_s : float
        CPU time the workers' task threads spent inside the runs (sum over
        chunks): what the runs cost on cores of their own, however busy the
        machine was with other work.
    """

    runs: int
    done_before: int
    computed: int
    wall_time_s: float
    plant_s: float
    busy_s: float
    workers: int
    chunk_runs: int
    run_wall_s: float
    cpu_s: float = 0.0


@lru_cache(maxsize=64)
def _duration_s(maneuver: str, duration_s: float | None) -> float:
    return make_maneuver(maneuver, duration_s).duration_s


def run_duration_s(spec: SweepSpec, maneuver: str) -> float:
    """Simulated length of a run of ``maneuver`` in ``spec``."""
    return _duration_s(maneuver, spec.duration_s)


def _base_row(spec: SweepSpec, run: Run) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": run.run_id, "run_index": run.index, "sample": run.sample,
                           "maneuver": run.maneuver, "controller": run.controller,
                           "seed": run.seed, "duration_s": run_duration_s(spec, run.maneuver),
                           "settings": None}
    row.update(run.values)
    return row


def _result_row(base: dict[str, Any], res: RunResult, run_time_s: float) -> dict[str, Any]:
    row = dict(base)
    for k in METRIC_KEYS:
        v: Any = res.metrics.get(k)
        row[k] = None if v is None else (int(v) if k in INT_METRICS else float(v))
    row.update(status=res.status, error=res.error, engine=res.engine or None,
               plant_s=res.plant_s, run_time_s=run_time_s)
    return row


def run_chunk(chunk: list[tuple[dict[str, Any], RunSpec]]
              ) -> tuple[list[dict[str, Any]], float, float]:
    """One task: run the chunk's specs in one batch; its rows, the wall time it took
    and the CPU time of the thread that ran it.

    A run's ``run_time_s`` is the time since the run finished before it (the
    first GPC run of a set also carries the set's identification).
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    done: list[tuple[int, float]] = []
    results = run_batch([spec for _, spec in chunk],
                        progress=lambda r: done.append((id(r), time.perf_counter())))
    took, prev = {}, t0
    for rid, t in done:
        took[rid], prev = t - prev, t
    rows = [_result_row(base, res, took[id(res)])
            for (base, _), res in zip(chunk, results, strict=True)]
    return rows, time.perf_counter() - t0, time.thread_time() - c0


def _chunks(spec: SweepSpec, pending: Iterable[Run], chunk_runs: int,
            record: Callable[[list[dict[str, Any]]], None]
            ) -> Iterator[list[tuple[dict[str, Any], RunSpec]]]:
    """Chunks of whole parameter sets; a set that fails its checks is recorded, not run."""
    chunk: list[tuple[dict[str, Any], RunSpec]] = []
    sample, params, settings, error = -1, None, None, None
    calibration = spec.models.calibration if spec.models is not None else None
    for run in pending:
        if run.sample != sample:
            if len(chunk) >= chunk_runs:
                yield chunk
                chunk = []
            sample = run.sample
            try:
                params, settings, error = spec.params_for(run), spec.settings_for(run), None
            except ValueError as exc:
                params, settings, error = None, None, str(exc)
        base = _base_row(spec, run)
        if params is None:
            record([{**base, **dict.fromkeys(METRIC_KEYS), "status": INVALID,
                     "error": error, "engine": None, "plant_s": 0.0, "run_time_s": 0.0}])
            continue
        # GPC settings and the calibration apply to the GPC controllers only
        gpc = is_gpc(run.controller)
        own = settings if gpc else None
        if own is not None:
            base["settings"] = json.dumps(asdict(own), sort_keys=True, default=str)
        chunk.append((base, RunSpec(params, run.maneuver, run.controller, settings=own,
                                    seed=run.seed, duration_s=spec.duration_s,
                                    calibration=calibration if gpc else None)))
    if chunk:
        yield chunk


def warm_up(controllers: list[str]) -> None:
    """On a worker: import the engine and load its compiled code with one short run of
    each controller (on the default plant), so no chunk pays for it."""
    from ehb.params import PlantParams

    run_batch([RunSpec(PlantParams(), "step", c, duration_s=0.2) for c in controllers])


def auto_chunk_runs(spec: SweepSpec, pending: int, threads: int) -> int:
    """Runs per chunk: about ``CHUNK_PLANT_S`` of simulated time, and at least four
    chunks per worker thread while the sweep is large enough to share out."""
    mean_s = sum(run_duration_s(spec, m) for m in spec.maneuvers) / len(spec.maneuvers)
    by_time = max(1, math.ceil(CHUNK_PLANT_S / mean_s))
    by_share = max(1, math.ceil(pending / (4 * max(1, threads))))
    return min(by_time, by_share)


def _lock(out: Path) -> int:
    fd = os.open(out / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ValueError(f"another sweep is writing {out}; wait for it or use another "
                         "--out") from None
    return fd


def _calibration_words(cal: dict[str, str] | None) -> str:
    """A spec's ``calibration`` (``ModelSource.to_dict``) in words, for messages."""
    if not cal:
        return "each set's own identification"
    words = f"model file sha256 {cal['models_sha256'][:12]}..."
    if "controller_file_sha256" in cal:
        words += f" with controller file sha256 {cal['controller_file_sha256'][:12]}..."
    return words


def check_spec_file(spec: SweepSpec, out: Path) -> None:
    """Write ``out/spec.json``, or check that the one there is this spec's."""
    path = out / "spec.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except ValueError:
            old = {}
        if old.get("fingerprint") != spec.fingerprint:
            was, now = old.get("calibration"), spec.to_dict().get("calibration")
            why = (f": its GPC ran on {_calibration_words(was)}, this one on "
                   f"{_calibration_words(now)}; give the same --models and --controller-file"
                   if was != now else "")
            raise ValueError(f"{out} holds another sweep (spec {old.get('fingerprint')}, this "
                             f"one {spec.fingerprint}){why}; resume it with the command "
                             f"that started it (its spec is in {path}) or use another --out")
        return
    write_json(path, {"fingerprint": spec.fingerprint, **spec.to_dict()})


def execute(spec: SweepSpec, out: Path, *, workers: int | None = None,
            scheduler: str | None = None, chunk_runs: int | None = None,
            part_runs: int = PART_RUNS, progress: bool = True) -> Outcome:
    """Run every run of ``spec`` not yet in ``out``; see the module docstring.

    Raises
    ------
    ValueError
        ``out`` holds another spec's sweep, or another sweep is writing it.
    SweepIncomplete
        A chunk failed outside its runs (a lost cluster, a worker killed too
        often); the runs done are in the parts, and running again finishes.
    """
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    t_start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    try:
        check_spec_file(spec, out)
        done = finished_ids(out)
        # the spec's runs not yet done, walked lazily (all ids in the parts are this spec's)
        pending = (r for r in spec.runs() if r.run_id not in done)
        n_pending = spec.n_runs - len(done)
        writer = PartWriter(out, schema([a.info.name for a in spec.axes]), part_runs)
        if n_pending <= 0:                                # all done: no cluster needed
            return Outcome(spec.n_runs, len(done), 0, time.perf_counter() - t_start, 0.0,
                           0.0, 0, 0, 0.0)
        if scheduler is None:
            n = workers if workers is not None else (os.cpu_count() or 1)
            # loopback only; its HTTP routes on a free port, not a fixed one another holds
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=":0")
            client = Client(cluster)
        else:
            cluster = None
            client = Client(scheduler, timeout="30s")
            client.wait_for_workers(1, timeout=60)
        try:
            threads = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values())
            try:
                client.run(warm_up, list(spec.controllers))
            except Exception as exc:
                raise SweepIncomplete(f"the workers cannot run ehb ({type(exc).__name__}: "
                                      f"{exc}); install the same ehb on every worker") from None
            t_run = time.perf_counter()
            size = chunk_runs or auto_chunk_runs(spec, n_pending, threads)
            bar = tqdm(total=spec.n_runs, initial=len(done), unit="run", disable=not progress,
                       dynamic_ncols=True, smoothing=0.1)
            busy, cpu, plant_s, computed = 0.0, 0.0, 0.0, 0

            def record(rows: list[dict[str, Any]]) -> None:
                nonlocal computed
                writer.add(rows)
                bar.update(len(rows))
                computed += len(rows)

            chunks = _chunks(spec, pending, size, record)
            ac = as_completed()
            for chunk in chunks:
                ac.add(client.submit(run_chunk, chunk, pure=False))
                if ac.count() >= IN_FLIGHT_PER_THREAD * max(1, threads):
                    break
            for fut in ac:
                try:
                    rows, took, took_cpu = fut.result()
                except Exception as exc:
                    for f in list(ac.futures):
                        f.cancel()
                    raise SweepIncomplete(f"a chunk of runs failed outside its runs "
                                          f"({type(exc).__name__}: {exc}); the runs done "
                                          "are kept: run the same command again to "
                                          "finish") from None
                fut.release()
                busy += took
                cpu += took_cpu
                plant_s += sum(r["plant_s"] for r in rows)
                record(rows)
                nxt = next(chunks, None)
                if nxt is not None:
                    ac.add(client.submit(run_chunk, nxt, pure=False))
            run_wall = time.perf_counter() - t_run
            bar.close()
        finally:
            writer.flush()
            client.close()
            if cluster is not None:
                cluster.close()
        return Outcome(spec.n_runs, len(done), computed, time.perf_counter() - t_start,
                       plant_s, busy, threads, size, run_wall, cpu)
    finally:
        os.close(lock)
