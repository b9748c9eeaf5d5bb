"""The physical limit a pressure controller is measured against.

``time_optimal_t90`` is the rise time no controller can beat on a given plant:
the motor at full PWM from rest, the valve closed. ``ehb simulate`` reports it
next to the metrics of an 8 MPa step, and Figure 22's check compares the GPC
with it.

The plant is stepped one 1 ms tick at a time until the true pressure first
reaches 90 % of the target. With numba, the whole run is one compiled call
(``_rise``: the plant kernel tick by tick, the same sums and comparisons as
the Python loop, which stays the readable reference: ``compiled=False``).
"""

from __future__ import annotations

import os
from typing import Any

from ehb.params import PlantParams
from ehb.plant.embed import HAVE_NUMBA, STATE_Y, kernel, kernel_arrays, runs_kernel
from ehb.plant.model import Plant
from ehb.plant.trace import PlantTrace

#: the longest rise looked for (s)
T_MAX_S = 10.0


class UnreachableTarget(RuntimeError):
    """Full motor PWM does not bring the plant to 90 % of the target: no t90 exists."""


_advance = kernel()


def _rise(P: Any, X: Any, bufq: Any, bufx: Any, out: Any, level: float, dt: float,
          t_max: float) -> tuple[float, bool]:  # pragma: no cover - jit
    """The loop of ``time_optimal_t90`` on the kernel: (t, reached)."""
    t = 0.0
    while X[STATE_Y] * 1e-6 < level:          # Plant.pressure_mpa
        _advance(P, X, bufq, bufx, 1.0, 0.0, 1, out, 0)
        t += dt
        if t > t_max:
            return t, False
    return t, True


def _compile(fn: Any) -> Any:
    if not HAVE_NUMBA or os.environ.get("EHB_NO_NUMBA", "") not in ("", "0"):
        return None
    from ehb.jit import njit_cached

    # the plant kernel is compiled in: its cache goes when the kernel changes
    return njit_cached(fn, depends=("ehb.plant.kernel", "ehb.plant.embed"), nogil=True)


_rise_jit = _compile(_rise)


def time_optimal_t90(params: PlantParams, target_mpa: float, *, compiled: bool = True
                     ) -> float:
    """t90 of the physical limit: full motor PWM from rest until ``target_mpa``.

    The plant is stepped at 1 ms with the motor at PWM 1 until the true pressure
    first reaches 90 % of the target (what it does after that does not matter).
    Raises ``UnreachableTarget`` when it does not within 10 s. ``compiled``
    runs the loop as one numba call (default, when numba is there); ``False``
    steps it from Python. Both give the same t to the bit.
    """
    plant = Plant(params)
    t, level = 0.0, 0.9 * target_mpa
    if compiled and _rise_jit is not None and runs_kernel(plant):
        ka = kernel_arrays(plant, PlantTrace(1))
        t, reached = _rise_jit(ka.P, ka.X, ka.bufq, ka.bufx, ka.out, level, plant.dt_s,
                               T_MAX_S)
    else:
        reached = True
        while plant.pressure_mpa < level:
            plant.advance(1.0, 0.0, 1)
            t += plant.dt_s
            if t > T_MAX_S:
                reached = False
                break
    if not reached:
        raise UnreachableTarget(f"full motor PWM does not reach {level:g} MPa (90 % of "
                                f"the target) within 10 s on this parameter set")
    return t
