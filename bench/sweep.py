"""Sweep throughput: simulated plant-seconds per wall second with 1 and 2 workers.

First the one-core table of ``bench/sweep_speed.py`` (the plant kernel alone, the
Python loop and the compiled loop on the 10 s ``track``, ``--repeat`` times).
Then it runs the same ``ehb sweep`` spec (by default 32 bulk-modulus and
motor-resistance variants x ``step`` and ``track`` x ``pid-dz`` and
``gpc-dz``: 128 runs, 768 plant-s, each set's GPC identified once) on a local
dask cluster of 1 and then 2 worker processes, each into a fresh folder, and
prints for each: wall time with the cluster's start, the time from the first
chunk handed out to the last one back (workers already warm), plant-seconds per
second over that time, the workers' busy share of it (what chunking and
scheduling leave idle is the rest), plant-seconds per CPU second of the
workers' task threads (what the runs cost on cores of their own), and the
workers' CPU time over their share of the window (below 100 % when other jobs
hold the cores), and the CPU time of the client (this process: it hands out
the chunks and writes the parts; the cluster's start included). Then the
2-worker efficiency: the 2-worker throughput over twice the 1-worker one by
wall time, and as the CPU time gives it (each worker's plant-s per CPU second
times its busy share, 2 workers over 1): on a machine shared with other jobs
the wall-time figure mostly measures them.

``--memory`` instead runs a 20,000-run sweep of short runs (5,000 variants x
``step`` and ``ramp`` x ``pid`` and ``pid-dz``, 0.6 s each) with 2 workers and
prints the peak resident memory of the client and of each worker process
(``--samples 50`` for the same with 200 runs, to compare).

GPC sweeps identify each variant's models on the virtual bench (once per set,
in ``ehb.sim.batch``); ``--controller pid-dz`` alone shows the loop's speed.
When a GPC controller is swept, the same sweep then runs a second time with
one calibration for every set (``ehb sweep --models``: the built-in plant's
model file, identified once before), on 256 sets by default
(``--calibrated-samples``), so the two are measured side by side.

Usage: ``python bench/sweep.py [--samples N] [--calibrated-samples N] [--controller NAME ...]
[--memory]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import psutil

from ehb.sim.controllers import is_gpc
from ehb.sweep.execute import Outcome, execute, run_duration_s
from ehb.sweep.specfile import SpecArgs, build_spec

PARAMS = ("wheel.bulk_modulus_pa=uniform:1.0e8:2.0e8", "motor.resistance_ohm=normal:0.08:0.008")


def _sweep(args: SpecArgs, workers: int, part_runs: int = 1000) -> tuple[Outcome, float]:
    """The outcome, and the CPU seconds of this (the client's) process over the sweep."""
    spec = build_spec(args)      # the model file is read again for each: the same bytes
    me = psutil.Process()
    c0 = sum(me.cpu_times()[:2])
    with tempfile.TemporaryDirectory() as tmp:
        o = execute(spec, Path(tmp) / "sw", workers=workers, progress=False,
                    part_runs=part_runs)
    return o, sum(me.cpu_times()[:2]) - c0


def throughput(samples: int, controllers: tuple[str, ...], models: str | None = None) -> None:
    args = SpecArgs(PARAMS, samples, ("step", "track"), controllers, models=models)
    spec = build_spec(args)
    plant_s = samples * len(controllers) * sum(run_duration_s(spec, m) for m in spec.maneuvers)
    how = ("the GPC on one model file (--models)" if models is not None
           else "each set's GPC identified on it")
    print(f"sweep: {spec.n_runs} runs, {plant_s:g} plant-s "
          f"({samples} variants x step, track x {', '.join(controllers)}; {how}); "
          f"load average {os.getloadavg()[0]:.2f} on {psutil.cpu_count()} cores")
    print(f"{'workers':>7s} {'wall s':>8s} {'run s':>8s} {'plant-s/s':>10s} {'busy %':>7s} "
          f"{'plant-s/cpu-s':>13s} {'cpu %':>6s} {'chunk':>6s} {'client cpu s':>12s}")
    rate, cpu_rate, busy = {}, {}, {}
    for w in (1, 2):
        o, client_cpu = _sweep(args, w)
        rate[w] = o.plant_s / o.run_wall_s
        cpu_rate[w] = o.plant_s / o.cpu_s
        busy[w] = o.busy_s / (o.workers * o.run_wall_s)
        print(f"{w:7d} {o.wall_time_s:8.2f} {o.run_wall_s:8.2f} {rate[w]:10.0f} "
              f"{100 * busy[w]:7.1f} {cpu_rate[w]:13.0f} "
              f"{100 * o.cpu_s / (o.workers * o.run_wall_s):6.1f} {o.chunk_runs:6d} "
              f"{client_cpu:12.2f}")
    # on cores of their own, w workers would give w * cpu_rate[w] * busy[w]
    print(f"2-worker efficiency: {100 * rate[2] / (2 * rate[1]):.0f} % by wall time; "
          f"{100 * cpu_rate[2] * busy[2] / (cpu_rate[1] * busy[1]):.0f} % by the workers' CPU "
          f"time and busy share (target 80 %); load average now {os.getloadavg()[0]:.2f}")


def memory(samples: int) -> None:
    args = SpecArgs(PARAMS, samples, ("step", "ramp"), ("pid", "pid-dz"), duration_s=0.6)
    me = psutil.Process()
    peak: dict[int, int] = {}
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set():
            for p in [me, *me.children(recursive=True)]:
                try:
                    peak[p.pid] = max(peak.get(p.pid, 0), p.memory_info().rss)
                except psutil.Error:
                    pass
            time.sleep(0.2)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    o, _ = _sweep(args, 2)
    stop.set()
    t.join()
    mib = {pid: rss / 2**20 for pid, rss in peak.items()}
    others = sorted((v for pid, v in mib.items() if pid != me.pid), reverse=True)
    print(f"{o.computed} runs, {o.plant_s:.0f} plant-s in {o.wall_time_s:.1f} s")
    print(f"peak RSS: client {mib[me.pid]:.0f} MiB; worker processes (largest first) "
          + ", ".join(f"{v:.0f}" for v in others[:4]) + " MiB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int,
                    help="parameter sets (default 32; with --memory 5000: 20,000 runs)")
    ap.add_argument("--controller", action="append", default=[],
                    help="controllers to sweep (default: pid-dz and gpc-dz)")
    ap.add_argument("--calibrated-samples", type=int, default=256,
                    help="parameter sets of the --models sweep (default %(default)s: it runs "
                         "about 15x faster, so more sets keep the cluster's start-up out)")
    ap.add_argument("--repeat", type=int, default=10,
                    help="repeats of the one-core loop timings (default %(default)s; "
                         "bench/sweep_speed.py alone: 30)")
    ap.add_argument("--memory", action="store_true", help="the 20,000-run memory check")
    a = ap.parse_args()
    if a.memory:
        memory(a.samples or 5000)
    else:
        from sweep_speed import loop_speeds  # bench/, beside this script

        loop_speeds(a.repeat)                     # one core: Python and compiled loops
        print()
        controllers = tuple(a.controller) or ("pid-dz", "gpc-dz")
        throughput(a.samples or 32, controllers)
        if any(is_gpc(c) for c in controllers):
            with tempfile.TemporaryDirectory() as tmp:
                print()
                throughput(a.calibrated_samples, controllers, _builtin_model_file(Path(tmp)))


def _builtin_model_file(folder: Path) -> str:
    """The built-in plant's model file (``ehb identify --bench --out``), as a user has one."""
    from ehb.ident.modelfile import write_models
    from ehb.params import PlantParams
    from ehb.sim.controllers import virtual_bench_model_file

    return str(write_models(folder / "builtin.toml", virtual_bench_model_file(PlantParams())))


if __name__ == "__main__":
    main()
