"""Shared pieces of the command line: the usage error, parsing helpers, printing."""

from __future__ import annotations

import argparse
import math
from typing import Any

from ehb.params import PlantParams


class UsageError(Exception):
    """Bad input from the user: reported with exit status 2."""


def load_params(path: str | None) -> PlantParams:
    if path is None:
        return PlantParams()
    try:
        return PlantParams.from_toml(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def number(kind: type, lo: float, hi: float, what: str, open_lo: bool = False) -> Any:
    """An argparse type: a ``kind`` (int or float) in [lo, hi] (or (lo, hi])."""
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            noun = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
        low_ok = value > lo if open_lo else value >= lo
        if not (low_ok and value <= hi and math.isfinite(value)):   # also false for NaN
            if hi == math.inf:
                rule = f"be a finite number {'>' if open_lo else '>='} {lo:g}"
            else:
                rule = f"lie in {'(' if open_lo else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"{what} must {rule}, got {text!r}")
        return value
    return parse


positive_float = number(float, 0.0, math.inf, "the value", open_lo=True)


def print_metrics(maneuver: str, controller: str, metrics: dict[str, object]) -> None:
    print(f"{maneuver} / {controller}")
    for key, value in metrics.items():
        shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
        print(f"  {key:20s} {shown}")


def delay_arg(text: str) -> int | None:
    if text == "auto":
        return None
    return int(number(int, 0, 100, "the delay in samples")(text))


nonneg_float = number(float, 0.0, math.inf, "the value")
order_arg_np = number(int, 1, 200, "Np")
order_arg = number(int, 1, 10, "a model or control order")
