"""Real-time pacing on absolute deadlines (Linux), with lateness statistics.

Deadline ``k`` is ``t0 + k * period`` on CLOCK_MONOTONIC, so errors never
accumulate (no drift). Each wait sleeps with ``clock_nanosleep(...,
TIMER_ABSTIME, ...)`` (through ctypes) until ``spin_s`` before the deadline and
spins for the rest; the thread's timer slack is lowered to 1 ns with
``prctl(PR_SET_TIMERSLACK)``. Where those calls are not available the pacer
falls back to ``time.sleep`` (and says so in ``method``).

Lateness is the wake-up time minus the deadline; a deadline is missed when a
tick starts later than one period after it (the tick's work could not finish
in time); a late tick is never skipped, the next deadline stays on the grid.
This is the only module of the library that reads a clock.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
PR_SET_TIMERSLACK = 29


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc() -> ctypes.CDLL | None:
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        lib.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int,
                                        ctypes.POINTER(_Timespec), ctypes.POINTER(_Timespec)]
        return lib
    except (OSError, AttributeError):
        return None


_LIBC = _libc()


def lower_timer_slack() -> bool:
    """Set this thread's timer slack to 1 ns; True when it worked."""
    if _LIBC is None:
        return False
    try:
        return int(_LIBC.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)) == 0
    except AttributeError:
        return False


MCL_CURRENT, MCL_FUTURE = 1, 2
#: the SCHED_FIFO priority of the bench's parts with ``realtime``: above every normal
#: process, below the kernel's watchdog threads at 99
RT_PRIORITY = 80


def make_realtime(priority: int = RT_PRIORITY, cpu: int | None = None) -> str:
    """This process in the real-time class: ``SCHED_FIFO`` at ``priority``, pinned to
    ``cpu`` (None: not pinned), its memory locked (``mlockall``: no page fault in a
    tick). The usual set-up of a Linux control loop; it needs root or
    ``CAP_SYS_NICE`` (and ``CAP_IPC_LOCK`` or a large enough memlock limit).

    Returns what was done, one line; each step that the system refused is named with
    its reason (the process then runs as before in that respect).
    """
    import os

    done: list[str] = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        done.append(f"SCHED_FIFO {priority}")
    except (OSError, AttributeError) as exc:
        done.append(f"SCHED_FIFO refused ({exc})")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            done.append(f"CPU {cpu}")
        except (OSError, AttributeError) as exc:
            done.append(f"CPU {cpu} refused ({exc})")
    if _LIBC is not None and int(_LIBC.mlockall(MCL_CURRENT | MCL_FUTURE)) == 0:
        done.append("memory locked")
    else:
        done.append("mlockall refused")
    return ", ".join(done)


@dataclass(frozen=True)
class PacingStats:
    """Lateness of a paced run, in microseconds."""

    ticks: int
    p50_us: float
    p99_us: float
    max_us: float
    missed: int
    method: str

    def to_dict(self) -> dict[str, float | int | str]:
        return {"ticks": self.ticks, "lateness_p50_us": self.p50_us,
                "lateness_p99_us": self.p99_us, "lateness_max_us": self.max_us,
                "missed_deadlines": self.missed, "pacing": self.method}


class NoGC:
    """Context: the cyclic garbage collector off (and a short GIL switch
    interval) while a paced loop runs.

    A full collection walks every container object and can stall a thread for
    tens of milliseconds, longer than a 1 kHz tick; reference counting still
    frees memory meanwhile, and the collector runs once at the end.
    """

    def __enter__(self) -> NoGC:
        import gc
        import sys

        self._was = gc.isenabled()
        self._switch = sys.getswitchinterval()
        gc.collect()
        gc.disable()
        # hand the interpreter lock between the bench's threads every 0.2 ms
        # (default 5 ms: one busy thread could hold a 1 kHz one for 5 ticks)
        sys.setswitchinterval(2e-4)
        return self

    def __exit__(self, *exc: object) -> None:
        import gc
        import sys

        sys.setswitchinterval(self._switch)
        if self._was:
            gc.enable()
        gc.collect()


def _sleep_until_ns(target_ns: int) -> None:
    """Sleep until ``target_ns`` on CLOCK_MONOTONIC (absolute), else ``time.sleep``."""
    if _LIBC is not None:
        ts = _Timespec(target_ns // 1_000_000_000, target_ns % 1_000_000_000)
        _LIBC.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(ts), None)
    else:  # pragma: no cover - non-Linux fallback
        time.sleep(max(target_ns - time.monotonic_ns(), 0) * 1e-9)


class Pacer:
    """Waits for deadlines ``t0 + k * period_s``; records the lateness of each.

    ``clock_ns`` and ``sleep_until_ns`` default to CLOCK_MONOTONIC and an
    absolute ``clock_nanosleep``; a test passes a simulated clock to check the
    grid without depending on how loaded the machine is.
    """

    def __init__(self, period_s: float, spin_s: float = 50e-6,
                 clock_ns: Callable[[], int] = time.monotonic_ns,
                 sleep_until_ns: Callable[[int], None] = _sleep_until_ns) -> None:
        if not period_s > 0:
            raise ValueError(f"pacing period must be > 0 s, got {period_s!r}")
        self.period_ns = round(period_s * 1e9)
        self.spin_ns = round(spin_s * 1e9)
        self.clock_ns = clock_ns
        self._sleep_until_ns = sleep_until_ns
        self.method = "clock_nanosleep" if _LIBC is not None else "time.sleep"
        if _LIBC is not None:
            lower_timer_slack()
        self._late: list[int] = []
        self.k = 0
        self.t0_ns = 0
        self.started = False

    def start(self, t0_ns: int | None = None) -> None:
        """Put deadline 0 at ``t0_ns`` (monotonic clock), default one period from now."""
        self.t0_ns = self.clock_ns() + self.period_ns if t0_ns is None else t0_ns
        self.k = 0
        self._late.clear()
        self.started = True

    def now_s(self) -> float:
        """Seconds since deadline 0 (may be negative before it)."""
        return (self.clock_ns() - self.t0_ns) * 1e-9

    def wait(self) -> int:
        """Sleep until the next deadline; returns the tick index it belongs to."""
        deadline = self.t0_ns + self.k * self.period_ns
        target = deadline - self.spin_ns
        clock = self.clock_ns
        if clock() < target:
            self._sleep_until_ns(target)
        while (now := clock()) < deadline:
            pass
        self._late.append(now - deadline)
        k = self.k
        self.k += 1
        return k

    def stats(self) -> PacingStats:
        late = np.array(self._late, dtype=float) / 1e3
        if late.size == 0:
            return PacingStats(0, 0.0, 0.0, 0.0, 0, self.method)
        missed = int(np.count_nonzero(late > self.period_ns / 1e3))
        return PacingStats(int(late.size), float(np.percentile(late, 50)),
                           float(np.percentile(late, 99)), float(late.max()), missed,
                           self.method)
