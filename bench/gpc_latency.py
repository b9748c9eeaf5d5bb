"""GPC per-step latency against OSQP and daqp on the same QPs; closed-loop speed.

The motor GPC with the paper's horizons (Np = 8, Nu = 2, T observer) is replayed
on the measurement sequence of a closed-loop run on the plant (so the
constraints are active as often as in use). For every step:

* ehb: ``GPC.step`` -- observation, free response and the constrained QP in
  closed form, all together;
* the same step's QP as data (``GPC.qp``: H, f, A_ineq, b_ineq) solved by OSQP
  (warm-started, eps 1e-9) and by daqp; the largest difference of the first
  move to ours is printed.

Then the closed loop with the GPC on the nonlinear plant, simulated seconds
per wall second. Usage: ``python bench/closed_loop.py`` for the PID loop;
``python bench/gpc_latency.py [--steps N]`` here (needs ``pip install -e .[bench]``).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import daqp
import numpy as np
import osqp
from scipy import sparse

from ehb.control.gpc import GPC
from ehb.params import PlantParams
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import MOTOR_GPC, identified_models, make_controller


def record_measurements(params: PlantParams, n: int) -> list[tuple[float, float]]:
    """(reference, measured pressure) pairs the motor channel sees in use."""
    pairs: list[tuple[float, float]] = []
    while len(pairs) < n:
        for name in ("track", "staircase", "step"):
            ctl = make_controller("gpc", params)
            r = simulate(make_maneuver(name), ctl, params, seed=len(pairs))
            k = np.arange(0, r.t.size - 1, 10)
            pairs += list(zip(r.pressure_ref[k].tolist(), r.pressure_measured[k].tolist(),
                              strict=True))
    return pairs[:n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    args = ap.parse_args()
    params = PlantParams()
    model = identified_models(params).motor_model
    settings = replace(MOTOR_GPC, Np=8, Nu=2, gamma=1.0)
    pairs = record_measurements(params, args.steps)

    # 1. ehb's step, timed alone (observation + free response + QP)
    gpc = GPC(model, settings)
    lat = np.empty(len(pairs))
    for i, (r, y) in enumerate(pairs):
        t0 = time.perf_counter_ns()
        gpc.step(0.0, r, y)
        lat[i] = time.perf_counter_ns() - t0
    lat_us = lat[100:] / 1e3

    # 2. the same QPs for OSQP and daqp (state replayed step by step)
    ref = GPC(model, settings)
    qps, ours = [], []
    for r, y in pairs:
        saved = (list(ref._yp), list(ref._dup), ref.u_prev)
        ref._observe(y)
        qps.append((ref.qp(r), ref.u_prev))
        ref._yp, ref._dup, ref.u_prev = list(saved[0]), list(saved[1]), saved[2]
        ours.append(ref.step(0.0, r, y) - saved[2])
    ours_arr = np.array(ours)
    n = settings.Nu
    qp0 = qps[0][0]
    solver = osqp.OSQP()
    solver.setup(sparse.csc_matrix(qp0.H), qp0.f, sparse.csc_matrix(qp0.A_ineq),
                 np.full(2 * n, -np.inf), qp0.b_ineq, eps_abs=1e-9, eps_rel=1e-9,
                 verbose=False, warm_starting=True, polishing=False, max_iter=100000)
    t_osqp, t_daqp, d_osqp, d_daqp = [], [], [], []
    lower = np.full(2 * n, -1e30)
    sense = np.zeros(2 * n, dtype=np.int32)
    for (qp, _), du in zip(qps, ours_arr, strict=True):
        t0 = time.perf_counter_ns()
        solver.update(q=qp.f, u=qp.b_ineq)
        res = solver.solve()
        t_osqp.append(time.perf_counter_ns() - t0)
        d_osqp.append(abs(res.x[0] - du))
        t0 = time.perf_counter_ns()
        x, _, flag, _ = daqp.solve(qp.H, qp.f, qp.A_ineq, qp.b_ineq, lower, sense)
        t_daqp.append(time.perf_counter_ns() - t0)
        d_daqp.append(abs(x[0] - du))
    to, td = np.array(t_osqp[100:]) / 1e3, np.array(t_daqp[100:]) / 1e3
    sat = float(np.mean([(abs(d) > 0) for d in ours_arr]))
    print(f"GPC step (Np = {settings.Np}, Nu = {settings.Nu}), {lat_us.size} steps replayed "
          f"from closed-loop runs ({sat:.0%} with a move):")
    print(f"  ehb GPC.step (free response + QP)   median {np.median(lat_us):6.2f} us   "
          f"p99 {np.percentile(lat_us, 99):6.2f} us")
    print(f"  OSQP solve, warm, eps 1e-9          median {np.median(to):6.2f} us   "
          f"p99 {np.percentile(to, 99):6.2f} us   max |du - ours| {max(d_osqp):.2e}")
    print(f"  daqp solve                          median {np.median(td):6.2f} us   "
          f"p99 {np.percentile(td, 99):6.2f} us   max |du - ours| {max(d_daqp):.2e}")
    print(f"  ratio OSQP / ehb (medians): {np.median(to) / np.median(lat_us):.1f}x;  "
          f"daqp / ehb: {np.median(td) / np.median(lat_us):.1f}x")

    print("closed loop on the nonlinear plant, 10 s, simulated s per wall s:")
    for name, motor in (("gpc-dz (default, Np 13 Nu 1)", None),
                        ("gpc-dz (paper, Np 8 Nu 2)", settings)):
        for man in ("step", "track"):
            m = make_maneuver(man, duration_s=10.0)
            walls = []
            for _ in range(5):
                ctl = make_controller("gpc-dz", params, motor_gpc=motor)
                t0 = time.perf_counter()
                simulate(m, ctl, params)
                walls.append(time.perf_counter() - t0)
            w = float(np.median(walls))
            print(f"  {name:30s} {man:6s} {w * 1e3:7.2f} ms  {10.0 / w:7.0f} x real time")


if __name__ == "__main__":
    main()
