"""numba, where the library compiles: one switch and one marker for compiled parts.

``EHB_NO_NUMBA=1`` in the environment runs every compiled part as the plain
Python it is written in (the readable twin, for debugging and for checking the
two agree). ``jitable`` marks a small function that a jitted caller compiles
into itself and that stays plain Python when called from Python.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import cache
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



# Python's min/max keep the first argument unless the second is strictly
# smaller/larger; these do the same in compiled code (it matters only for signed zeros).

@jitable
def pmax(a: float, b: float) -> float:
    """Python's ``max(a, b)``."""
    return b if b > a else a


@jitable
def pmin(a: float, b: float) -> float:
    """Python's ``min(a, b)``."""
    return b if b < a else a

@cache
def _sources_digest(modules: tuple[str, ...]) -> str:
    """sha256 of the source files of ``modules`` (imported if need be), read once per set."""
    import hashlib
    import inspect
    import sys
    from pathlib import Path

    digest = hashlib.sha256()
    for name in modules:
        mod = sys.modules.get(name) or __import__(name, fromlist=["_"])
        digest.update(Path(inspect.getfile(mod)).read_bytes())
    return digest.hexdigest()


def njit_cached(fn: _F, depends: tuple[str, ...] = (), **options: Any) -> _F:
    """``numba.njit(cache=True, **options)(fn)``, its cache dropped when a dependency changed.

    numba's on-disk cache is keyed on the source file of ``fn`` alone: a
    ``jitable`` twin it compiles in from another module (``depends``, module
    names) can change and the stale machine code would still be loaded. Here a
    digest of ``fn``'s module and of ``depends`` is kept beside numba's cache
    files (``__pycache__/<module>.<function>.deps``); when it differs, this
    function's cache files are removed before numba looks for them. Where
    ``__pycache__`` cannot be written numba keeps its cache elsewhere and an
    install replaces every file at once, so nothing is done there.
    """
    import inspect
    from pathlib import Path

    import numba

    digest = _sources_digest((fn.__module__, *depends))
    src = Path(inspect.getfile(fn))
    cache = src.parent / "__pycache__"
    prefix = f"{src.stem}.{fn.__qualname__}"
    stamp = cache / f"{prefix}.deps"
    try:
        if not stamp.is_file() or stamp.read_text() != digest:
            for old in cache.glob(f"{prefix}-*.nb[ic]"):
                old.unlink(missing_ok=True)
            cache.mkdir(exist_ok=True)
            tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
            tmp.write_text(digest)
            os.replace(tmp, stamp)
    except OSError:       # a read-only install: numba's own locator applies
        pass
    return numba.njit(cache=True, **options)(fn)
