"""Closed-loop speed on one core: plant kernel alone, Python loop, compiled loop.

Simulated plant-seconds per wall second for ``gpc-dz`` on the 10 s ``track``
maneuver (plant 1 kHz with 4 substeps, controller 100 Hz, valve channel
50 Hz, sensor noise), all in one process and interleaved so that machine
noise hits each alike:

* plant kernel alone, one call: 10 s at full motor PWM, valve closed (the
  issue's yardstick: ``Plant.advance_into``, no controller, no sensor);
* plant kernel alone on the run's own commands: the same plant work as the
  closed loop (the valve's PWM carrier costs more than a closed valve), the
  commands of a ``gpc-dz`` run replayed period by period from a compiled
  function, without controller and sensor;
* Python loop: ``ehb.sim.simulate`` (the controller as Python objects);
* compiled loop, whole call: ``ehb.sim.compiled.simulate_compiled``
  (schedule, noise draw, packing the controller, the result record);
* compiled loop as a batch runs it: ``run_compiled`` with the controller
  packed and the schedule made once (what ``ehb.sim.batch`` does per run);
  and the same with the sensor noise of the seed drawn before (a batch draws
  it once per seed, for all the maneuvers and controllers run on it).

Prints the fastest of ``--repeat`` runs in the thread's CPU time (what a core
of its own gives; wall-clock fastest and median beside it) and the ratios
compiled / plant-only.
Usage: ``python bench/sweep_speed.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ehb.control.compiled import pack_controller
from ehb.jit import njit_cached
from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant.embed import kernel, kernel_arrays
from ehb.sim.compiled import noise_sequence, run_compiled, schedule, simulate_compiled
from ehb.sim.controllers import make_controller
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import make_maneuver

_advance = kernel()


def _replay_py(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, um: Any, uv: Any, n: int,
               n_ctrl: int) -> None:  # pragma: no cover - jit
    """The plant kernel over recorded commands, one call per control period."""
    for k in range(0, n, n_ctrl):
        _advance(P, X, bufq, bufx, um[k], uv[k], min(n_ctrl, n - k), out, k + 1)


# as the compiled loop; recompiled when the kernel's source changes (numba's own
# cache would keep the kernel it was first compiled with)
_replay = njit_cached(_replay_py, depends=("ehb.plant.kernel", "ehb.plant.embed"), _nrt=False)


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    """Wall time and this thread's CPU time of ``fn()`` (s)."""
    c0, t0 = time.thread_time(), time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.thread_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    loop_speeds(ap.parse_args().repeat)


def loop_speeds(repeat: int = 30) -> None:
    """Print the one-core table (``bench/sweep.py`` prints it before its sweeps)."""
    params = PlantParams()
    maneuver = make_maneuver("track")
    T = maneuver.duration_s
    ctrl = make_controller("gpc-dz", params)
    plant = Plant(params)
    n = round(T / plant.dt_s)
    trace = PlantTrace(n + 1)
    ref_run = simulate_compiled(maneuver, ctrl, params)          # compile, and the commands
    cc = pack_controller(ctrl)
    sched = schedule(maneuver, cc, plant, 0)
    um = np.ascontiguousarray(ref_run.motor_pwm)
    uv = np.ascontiguousarray(ref_run.valve_pwm)
    n_ctrl = round(cc.dt_s / plant.dt_s)
    noise = noise_sequence(params, 0, n + 1)

    def plant_one_call() -> None:
        plant.reset(0.0)
        plant.advance_into(1.0, 0.0, n, trace, 1)

    def plant_replay() -> None:
        plant.reset(0.0)
        ka = kernel_arrays(plant, trace)
        _replay(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, um, uv, n, n_ctrl)

    cases: dict[str, Callable[[], object]] = {
        "plant kernel alone, one call, full motor PWM": plant_one_call,
        "plant kernel alone, the run's commands": plant_replay,
        "Python loop (ehb.sim.simulate)": lambda: simulate(maneuver, ctrl, params),
        "compiled loop, whole call (simulate_compiled)":
            lambda: simulate_compiled(maneuver, ctrl, params),
        "compiled loop as a batch runs it (run_compiled)":
            lambda: run_compiled(maneuver, cc, plant, 0, "gpc-dz", sched),
        "the same, the seed's noise drawn before (run_compiled)":
            lambda: run_compiled(maneuver, cc, plant, 0, "gpc-dz", sched, noise),
    }
    plant_replay()
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for i in range(repeat):
        for name, fn in cases.items():
            if name.startswith("Python") and i >= max(3, repeat // 5):
                continue                                         # slow; fewer repeats
            w, c = _timed(fn)
            wall[name].append(w)
            cpu[name].append(c)
    # the fastest of the repeats, in this thread's CPU time: what the code costs on
    # a core of its own (on a shared machine wall-clock medians mostly measure the
    # other jobs); the wall-clock fastest and median beside it
    best = {k: min(v) for k, v in cpu.items()}
    n_py = len(cpu["Python loop (ehb.sim.simulate)"])
    print(f"gpc-dz on the {T:g} s track maneuver, one core; fastest of {repeat} "
          f"(Python loop: of {n_py}) in CPU time [wall: fastest, median]:")
    for name, t in best.items():
        print(f"  {name:56s} {t * 1e3:7.2f} ms {T / t:8.0f} plant-s/s  "
              f"[{min(wall[name]) * 1e3:.2f}, {statistics.median(wall[name]) * 1e3:.2f} ms]")
    one, replay = (best["plant kernel alone, one call, full motor PWM"],
                   best["plant kernel alone, the run's commands"])
    for name in ("compiled loop, whole call (simulate_compiled)",
                 "compiled loop as a batch runs it (run_compiled)",
                 "the same, the seed's noise drawn before (run_compiled)"):
        print(f"ratio {name.split(' (')[0]} / plant-only: {one / best[name]:.2f} "
              f"(one call, full PWM), {replay / best[name]:.2f} (the run's commands)")
    batch = best["compiled loop as a batch runs it (run_compiled)"]
    print(f"compiled loop (batch) vs Python loop: "
          f"{best['Python loop (ehb.sim.simulate)'] / batch:.1f}x faster")

if __name__ == "__main__":
    main()
