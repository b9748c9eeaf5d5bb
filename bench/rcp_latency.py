"""Bench timing: CAN round trip on the virtual bus, and pacing of bench runs.

* round trip: a frame sent on a python-can ``virtual`` bus, echoed by a second
  thread, received back; median, p99 and max over ``--frames`` frames;
* bench runs of ``--seconds`` (default 60 s; ``ehb rcp run``: unit at 1 kHz and
  the GPC with dead zone at 100 Hz), as two processes on the ``ehb_local`` bus
  and as two threads on a virtual bus, idle and with one core kept busy by
  another process: each part's pacing lateness (p50, p99, max) and missed
  deadlines, the frames, and the RMS difference of the pressure trace to
  ``ehb simulate`` of the same maneuver in this run;
* ``--realtime yes|both``: the two processes also in the real-time class
  (``ehb.rcp.pacing.make_realtime``: SCHED_FIFO 80, a core each, memory locked).

Usage: ``python bench/rcp_latency.py [--frames N] [--seconds S] [--kind K] [--loaded L]
[--realtime R]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np

from ehb.params import PlantParams
from ehb.rcp.run import run_in_process, run_in_processes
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


def _load(seconds: float) -> subprocess.Popen[bytes]:
    """One busy process (one core loaded) for ``seconds``."""
    code = f"import time\nt=time.time()\nwhile time.time()-t<{seconds}: pass"
    return subprocess.Popen([sys.executable, "-c", code])


def bench_run(kind: str, seconds: float, loaded: bool, realtime: bool = False) -> None:
    params = PlantParams()
    m = make_maneuver("track", duration_s=seconds)
    hog = _load(seconds + 30.0) if loaded else None
    try:
        t0 = time.perf_counter()
        if kind == "processes":
            bench = run_in_processes(m, make_controller("gpc-dz", params), params,
                                     realtime=realtime)
        else:
            bench = run_in_process(m, make_controller("gpc-dz", params), params)
        wall = time.perf_counter() - t0
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    sim = simulate(m, make_controller("gpc-dz", params), params)
    n = min(sim.t.size, bench.result.t.size)
    rms = float(np.sqrt(np.mean((sim.pressure[:n] - bench.result.pressure[:n]) ** 2)))
    print(f"{seconds:g} s bench run (track, gpc-dz), two {kind}, "
          f"{'one core loaded' if loaded else 'idle'}, {wall:.1f} s wall:")
    if bench.unit.realtime is not None:
        print(f"  real-time: unit {bench.unit.realtime}; controller {bench.controller.realtime}")
    for name, rep in (("unit at 1 kHz", bench.unit), ("controller at 100 Hz", bench.controller)):
        p = rep.pacing
        if p is None:
            continue
        print(f"  {name}: lateness p50 {p.p50_us:.1f} us, p99 {p.p99_us:.1f} us, max "
              f"{p.max_us:.1f} us, missed {p.missed} of {p.ticks}")
    s = bench.summary()
    print(f"  frames sent {s['frames_sent']}, bad {s['frames_bad']}, safe-state entries "
          f"{s['safe_state_entries']}; pressure against ehb simulate: RMS {rms * 1e3:.1f} kPa")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--kind", choices=["processes", "threads", "both"], default="both")
    ap.add_argument("--loaded", choices=["no", "yes", "both"], default="both",
                    help="also run with one core kept busy by another process")
    ap.add_argument("--realtime", choices=["no", "yes", "both"], default="no",
                    help="two processes: also (or only) in the real-time class (SCHED_FIFO, "
                         "a core each, memory locked; needs root or CAP_SYS_NICE)")
    args = ap.parse_args()
    rt = round_trip(args.frames)
    print(f"virtual-bus round trip, {rt.size} frames: median {np.median(rt):.1f} us, "
          f"p99 {np.percentile(rt, 99):.1f} us, max {rt.max():.1f} us")
    kinds = ["processes", "threads"] if args.kind == "both" else [args.kind]
    loads = [False, True] if args.loaded == "both" else [args.loaded == "yes"]
    rts = [False, True] if args.realtime == "both" else [args.realtime == "yes"]
    for loaded in loads:
        for kind in kinds:
            for rt in rts if kind == "processes" else [False]:
                bench_run(kind, args.seconds, loaded, rt)


if __name__ == "__main__":
    main()
