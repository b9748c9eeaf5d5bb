"""Closed-loop speed: simulated seconds per wall second, ehb's loop vs solve_ivp.

Runs, in one process and interleaved so that machine noise hits both alike:

* ehb: ``simulate`` with the PID on the 10 s, 8 MPa step (plant 1 kHz with 4
  substeps, controller 100 Hz, valve channel 50 Hz, sensor noise);
* reference: what a user would otherwise write: the same PID stepped every 10 ms
  around ``scipy.integrate.solve_ivp`` (RK45 and LSODA) on the plant's
  continuous equations (``ehb.plant.continuous.rhs``, the valve PWM averaged
  through the nominal valve map, no transport delays);
* ehb's kernel as plain Python (no numba), on a 1 s run, for scale.

Prints the medians of ``--repeat`` runs and the ratios. Usage:
``python bench/closed_loop.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from ehb.params import PlantParams
from ehb.plant import Plant
from ehb.plant.continuous import rhs
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import make_controller


def run_ehb(params: PlantParams, duration: float, compiled: bool = True) -> float:
    m = make_maneuver("step", duration_s=duration)
    ctl = make_controller("pid", params)
    plant = Plant(params, compiled=compiled)
    t0 = time.perf_counter()
    simulate(m, ctl, plant=plant)
    return time.perf_counter() - t0


def run_solve_ivp(params: PlantParams, duration: float, method: str) -> tuple[float, float]:
    m = make_maneuver("step", duration_s=duration)
    ctl = make_controller("pid", params)
    vmap = ctl.valve_map  # type: ignore[attr-defined]
    ctl.reset()
    s = np.zeros(3)
    dt = ctl.dt_s
    t0 = time.perf_counter()
    for k in range(round(duration / dt)):
        t = k * dt
        cmd = ctl.step(t, float(m.reference(np.array([t]))[0]), s[2] * 1e-6)
        opening = float(vmap(cmd.valve_pwm))
        sol = solve_ivp(rhs, (t, t + dt), s, method=method, args=(cmd.motor_pwm, opening, params),
                        rtol=1e-6, atol=[1e-3, 10.0, 10.0])
        s = sol.y[:, -1]
    return time.perf_counter() - t0, s[2] * 1e-6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    params = PlantParams()
    run_ehb(params, 0.1)                       # compile / load the numba cache
    T = 10.0
    ehb_t, rk_t, ls_t = [], [], []
    for _ in range(args.repeat):
        ehb_t.append(run_ehb(params, T))
        rk_t.append(run_solve_ivp(params, T, "RK45")[0])
        ls_t.append(run_solve_ivp(params, T, "LSODA")[0])
    py_t = run_ehb(params, 1.0, compiled=False)
    e, r, lsd = (statistics.median(x) for x in (ehb_t, rk_t, ls_t))
    print(f"closed loop, PID, {T:g} s 8 MPa step, median of {args.repeat}:")
    print(f"  ehb simulate (numba kernel)   {e * 1e3:9.2f} ms  {T / e:10.0f} x real time")
    print(f"  solve_ivp RK45 per 10 ms      {r * 1e3:9.2f} ms  {T / r:10.1f} x real time")
    print(f"  solve_ivp LSODA per 10 ms     {lsd * 1e3:9.2f} ms  {T / lsd:10.1f} x real time")
    print(f"  ehb kernel as plain Python    {py_t * 1e3:9.2f} ms  {1.0 / py_t:10.1f} x real time"
          " (1 s run)")
    print(f"ratio ehb / solve_ivp RK45: {r / e:.0f}x faster; / LSODA: {lsd / e:.0f}x faster")


if __name__ == "__main__":
    main()
