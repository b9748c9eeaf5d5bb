"""The plant kernel with and without its rest substeps, side by side in one process.

The kernel takes rest substeps where the motor is stuck and off, the valve
closed below pull-in and both delay lines empty (docs/model.md §8); they give
the same numbers as the full substeps, to the bit. This script compiles the
kernel a second time with the rest substeps off (numba freezes the module's
``REST_PATH`` when it compiles) and times both, interleaved, on:

* 10 s at rest at 8 MPa (both commands 0);
* 10 s at full motor PWM from rest (no rest tick);
* the commands of a ``gpc-dz`` run of the 10 s ``track`` (85 % of its ticks
  at rest), replayed one control period (10 ms) per call, as the compiled
  loop calls the kernel.

It checks that both give the same bytes, and prints the fastest of
``--repeat`` runs in this thread's CPU time and the ratio.

Usage: ``python bench/kernel_rest.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant import kernel as K
from ehb.plant.embed import kernel_arrays
from ehb.sim.compiled import simulate_compiled
from ehb.sim.controllers import make_controller
from ehb.sim.maneuvers import make_maneuver


def _full_kernel() -> Any:
    """``K._advance`` compiled with the rest substeps off (REST_PATH frozen at False)."""
    K.REST_PATH = False
    try:
        fn = numba.njit(nogil=True)(K._advance)
        p = Plant(PlantParams())
        ka = kernel_arrays(p, PlantTrace(1))
        fn(ka.P, ka.X, ka.bufq, ka.bufx, 0.0, 0.0, 1, ka.out, 0)      # compile now
    finally:
        K.REST_PATH = True
    return fn


_FULL = _full_kernel()
_REST = K.advance_jit


# the kernels as globals and without reference counting, as the compiled loop has them
# (a closure variable is called through a slower path, and counting the five arrays
# in and out of every call costs more than a tick at rest)
@numba.njit(nogil=True, _nrt=False)
def _replay_rest(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, um: Any, uv: Any,
                 n: int, n_ctrl: int) -> None:  # pragma: no cover - jit
    for k in range(0, n, n_ctrl):
        _REST(P, X, bufq, bufx, um[k], uv[k], min(n_ctrl, n - k), out, k)


@numba.njit(nogil=True, _nrt=False)
def _replay_full(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, um: Any, uv: Any,
                 n: int, n_ctrl: int) -> None:  # pragma: no cover - jit
    for k in range(0, n, n_ctrl):
        _FULL(P, X, bufq, bufx, um[k], uv[k], min(n_ctrl, n - k), out, k)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    repeat = ap.parse_args().repeat
    params = PlantParams()
    n = 10_000
    run = simulate_compiled(make_maneuver("track"), make_controller("gpc-dz", params), params)
    n_ctrl = round(run.controller_dt_s / run.dt_s)      # the loop calls once a period
    um = np.ascontiguousarray(run.motor_pwm[:n])
    uv = np.ascontiguousarray(run.valve_pwm[:n])
    kernels = {"rest substeps": _REST, "full substeps only": _FULL}
    replays = {"rest substeps": _replay_rest, "full substeps only": _replay_full}
    plant, trace = Plant(params), PlantTrace(n)

    def case(name: str, what: str) -> Callable[[], bytes]:
        adv, rep = kernels[name], replays[name]

        def go() -> bytes:
            plant.reset(8.0 if what == "rest" else 0.0)
            ka = kernel_arrays(plant, trace)
            if what == "rest":
                adv(ka.P, ka.X, ka.bufq, ka.bufx, 0.0, 0.0, n, ka.out, 0)
            elif what == "full PWM":
                adv(ka.P, ka.X, ka.bufq, ka.bufx, 1.0, 0.0, n, ka.out, 0)
            else:
                rep(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, um, uv, n, n_ctrl)
            return ka.out.tobytes() + ka.X.tobytes()
        return go

    whats = ("rest", "full PWM", "track commands")
    best: dict[tuple[str, str], float] = {}
    for _ in range(repeat):
        for what in whats:
            outs = []
            for name in kernels:
                fn = case(name, what)
                c0 = time.thread_time()
                outs.append(fn())
                t = time.thread_time() - c0
                best[name, what] = min(best.get((name, what), t), t)
            assert outs[0] == outs[1], f"{what}: the two kernels differ"
    print(f"plant kernel, 10 s of plant time, fastest of {repeat} (CPU ms); both give the "
          "same bytes:")
    print(f"  {'case':18s} {'full substeps':>14s} {'rest substeps':>14s} {'ratio':>7s}")
    for what in whats:
        full, rest = best["full substeps only", what], best["rest substeps", what]
        print(f"  {what:18s} {full * 1e3:14.3f} {rest * 1e3:14.3f} {full / rest:7.2f}")


if __name__ == "__main__":
    main()
