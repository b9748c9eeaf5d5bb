"""numba, where the library compiles: one switch and one marker for compiled parts.

``EHB_NO_NUMBA=1`` in the environment runs every compiled part as the plain
Python it is written in (the readable twin, for debugging and for checking the
two agree). ``jitable`` marks a small function that a jitted caller compiles
into itself and that stays plain Python when called from Python.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

_F = TypeVar("_F", bound=Callable[..., Any])

#: False when ``EHB_NO_NUMBA`` is set (to anything but 0)
USE_NUMBA = os.environ.get("EHB_NO_NUMBA", "") in ("", "0")


def jitable(fn: _F) -> _F:
    """Plain Python here; compiled into the jitted caller when numba is used."""
    if not USE_NUMBA:
        return fn
    try:
        from numba.extending import register_jitable
    except ImportError:  # pragma: no cover - numba is a dependency
        return fn
    return register_jitable(fn)
