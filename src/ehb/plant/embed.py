"""The plant kernel for compiled loops outside this package (``ehb.sim.compiled``).

A loop compiled with numba cannot call ``Plant.advance_into`` (a Python
method) from inside itself; it calls the kernel function directly on the
plant's own arrays. This module hands out exactly that and no more, so the
kernel and its slot layout stay internal to ``ehb.plant``:

* :func:`kernel` -- the function ``advance(P, X, bufq, bufx, um, uv, n_ticks,
  out, row0)`` that ``Plant.advance_into`` calls (numba-compiled when numba is
  present, else the same code as plain Python);
* :func:`kernel_arrays` -- a plant's packed parameters, state and delay
  buffers and a trace's raw rows, all views: what the kernel does to them is
  what ``Plant.advance_into`` would have done, so the plant's read-outs
  (``pressure_mpa``, ``hydraulic_work_j``) and the trace's (``pressure_mpa``,
  ...) stay valid after a compiled run;
* :data:`STATE_Y` -- the state slot of the wheel pressure ``y`` (Pa), the
  one value a loop reads between calls (``Plant.pressure_mpa`` is
  ``X[STATE_Y] * 1e-6``), and :data:`OUTPUT_Y`, its column in a trace's rows
  (``PlantTrace.pressure_mpa`` is ``out[:, OUTPUT_Y] * 1e-6``);
* :func:`runs_kernel` -- whether a plant steps with :func:`kernel` (a plant
  built with ``compiled=False`` runs the plain-Python twin instead).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from ehb.plant import kernel as K
from ehb.plant.layout import Output, State
from ehb.plant.model import Plant
from ehb.plant.trace import PlantTrace

#: state slot of the wheel-cylinder pressure y (Pa)
STATE_Y = int(State.Y)
#: output column of the wheel-cylinder pressure y (Pa), end of tick
OUTPUT_Y = int(Output.Y)
#: whether :func:`kernel` is numba-compiled (else plain Python)
HAVE_NUMBA = K.HAVE_NUMBA


class KernelArrays(NamedTuple):
    """The kernel's arguments that belong to a plant and a trace (all views)."""

    P: np.ndarray
    X: np.ndarray
    bufq: np.ndarray
    bufx: np.ndarray
    out: np.ndarray


def kernel() -> Callable[..., Any]:
    """The plant's advance function (the one ``Plant.advance_into`` calls)."""
    return K.advance


def runs_kernel(plant: Plant) -> bool:
    """Whether ``plant`` advances with :func:`kernel` (not a ``compiled=False`` twin)."""
    return plant._kernel is K.advance


def kernel_arrays(plant: Plant, trace: PlantTrace) -> KernelArrays:
    """``plant``'s parameters, state and buffers and ``trace``'s raw SI rows."""
    return KernelArrays(plant._P, plant.X, plant._bufq, plant._bufx, trace._raw)
