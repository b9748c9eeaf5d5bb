"""Whole-tick scheduling: every rate a whole number of plant ticks, checked exactly."""

from __future__ import annotations


def whole_multiple(slow_s: float, fast_s: float, what: str) -> int:
    """``slow_s / fast_s`` as a whole number >= 1, or a ValueError naming ``what``."""
    n = slow_s / fast_s
    if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6 * n:
        raise ValueError(f"{what}: {slow_s:g} s is not a whole multiple of {fast_s:g} s")
    return round(n)
