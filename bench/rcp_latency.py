"""Bench timing: CAN round trip on the virtual bus, and pacing of a 10 s bench run.

* round trip: a frame sent on a python-can ``virtual`` bus, echoed by a second
  thread, received back; median, p99 and max over ``--frames`` frames;
* a 10 s in-process bench run (``ehb rcp run``: unit at 1 kHz and the GPC with
  dead zone at 100 Hz in two threads): the unit's pacing lateness (p50, p99,
  max), missed deadlines, frames, and the RMS difference of its pressure trace
  to ``ehb simulate`` of the same maneuver in this run.

Usage: ``python bench/rcp_latency.py [--frames N] [--seconds S]``
"""

from __future__ import annotations

import argparse
import threading
import time
import uuid

import can
import numpy as np

from ehb.params import PlantParams
from ehb.rcp.run import run_in_process
from ehb.sim import make_maneuver, simulate
from ehb.sim.controllers import make_controller


def round_trip(n: int) -> np.ndarray:
    ch = f"rt-{uuid.uuid4().hex[:6]}"
    a = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    b = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            m = b.recv(timeout=0.1)
            if m is not None and m.arbitration_id == 0x100:
                b.send(can.Message(arbitration_id=0x200, data=m.data, is_extended_id=False))

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        a.send(can.Message(arbitration_id=0x100, data=i.to_bytes(8, "little"),
                           is_extended_id=False))
        while True:
            m = a.recv(timeout=1.0)
            if m is not None and m.arbitration_id == 0x200:
                break
        out[i] = (time.perf_counter_ns() - t0) / 1e3
    stop.set()
    th.join()
    a.shutdown()
    b.shutdown()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    rt = round_trip(args.frames)
    print(f"virtual-bus round trip, {rt.size} frames: median {np.median(rt):.1f} us, "
          f"p99 {np.percentile(rt, 99):.1f} us, max {rt.max():.1f} us")
    params = PlantParams()
    m = make_maneuver("track", duration_s=args.seconds)
    ctl = make_controller("gpc-dz", params)
    t0 = time.perf_counter()
    bench = run_in_process(m, ctl, params)
    wall = time.perf_counter() - t0
    s = bench.summary()
    sim = simulate(m, make_controller("gpc-dz", params), params)
    n = min(sim.t.size, bench.result.t.size)
    rms = float(np.sqrt(np.mean((sim.pressure[:n] - bench.result.pressure[:n]) ** 2)))
    print(f"{args.seconds:g} s bench run (track, gpc-dz) in {wall:.2f} s wall:")
    print(f"  unit pacing at 1 kHz: lateness p50 {s['lateness_p50_us']:.1f} us, p99 "
          f"{s['lateness_p99_us']:.1f} us, max {s['lateness_max_us']:.1f} us, missed "
          f"{s['missed_deadlines']} of {bench.unit.pacing.ticks if bench.unit.pacing else 0}")
    print(f"  controller at 100 Hz: lateness p99 {s['controller_lateness_p99_us']:.1f} us, "
          f"missed {s['controller_missed_deadlines']}")
    print(f"  frames sent {s['frames_sent']}, bad {s['frames_bad']}, safe-state entries "
          f"{s['safe_state_entries']}")
    print(f"  pressure trace against ehb simulate: RMS difference {rms * 1e3:.1f} kPa")


if __name__ == "__main__":
    main()
