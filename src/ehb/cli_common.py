"""Shared pieces of the command line: the usage error, parsing helpers, printing."""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable
from typing import Any

from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN
from ehb.params import PlantParams

#: how long ``ehb rcp plant`` runs without ``--duration``
RCP_PLANT_RUN_S = 3600.0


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
np_arg = number(int, NP_MIN, NP_MAX, "Np")        # GPCSettings checks the same range
nu_arg = number(int, NU_MIN, NU_MAX, "Nu")
order_arg = number(int, 1, 10, "a model order")


def ranges(numbers: Iterable[int]) -> str:
    """``5, 6, 7, 8, 10, 11, 13`` -> ``"5-8, 10, 11, 13"``: runs of three or more as spans."""
    runs: list[list[int]] = []
    for n in sorted(set(numbers)):
        if runs and n == runs[-1][-1] + 1:
            runs[-1].append(n)
        else:
            runs.append([n])
    parts = [f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs]
    return ", ".join(parts)
