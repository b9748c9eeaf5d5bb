"""Fault specifications: ``KIND@T_S[:ARG]``, one parser, clear errors.

A fault is a kind, the time it starts (s from the start of the maneuver) and
one optional argument whose unit depends on the kind (table ``KINDS``). The
plant side (:class:`ehb.faults.plant.FaultyPlant`) applies it; the controller
side (:class:`ehb.faults.monitor.Supervisor`) has to find it.

Examples
--------
>>> parse_fault("sensor-offset@1.2:-1")
Fault(kind='sensor-offset', t_s=1.2, arg=-1.0)
>>> parse_fault("valve-stuck-open@0.5").arg is None
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Kind:
    """One fault kind: what it does, its argument's meaning, default and range."""

    group: str                 # "sensor", "motor", "valve", "supply", "hydraulic", "controller"
    what: str
    arg_what: str | None = None
    default: float | None = None
    lo: float = -math.inf
    hi: float = math.inf


#: every fault kind the plant side can inject (docs/faults.md)
KINDS: dict[str, Kind] = {
    "sensor-stuck": Kind("sensor", "pressure reading frozen at its value at T"),
    "sensor-offset": Kind("sensor", "pressure reading shifted", "offset in MPa", 1.0, -5.0, 5.0),
    "sensor-drift": Kind("sensor", "pressure reading drifts", "rate in MPa/s", 0.5, -5.0, 5.0),
    "sensor-noise": Kind("sensor", "a 0.1 s noise burst on the reading",
                         "noise sigma in MPa", 0.5, 0.0, 5.0),
    "sensor-nan": Kind("sensor", "pressure reading NaN (no valid conversion) from T"),
    "sensor-high": Kind("sensor", "pressure reading above full scale (short to supply)"),
    "sensor-dropout": Kind("sensor", "no new pressure sample (the last one held)",
                           "duration in s", 0.05, 0.0, 10.0),
    "motor-open": Kind("motor", "motor open circuit: no current, the rotor coasts"),
    "motor-short": Kind("motor", "winding short; the drive's current limit chops the duty",
                        "fraction of the winding shorted", 0.5, 0.0, 0.9),
    "motor-stall": Kind("motor", "seized pump: the rotor cannot turn"),
    "valve-stuck-closed": Kind("valve", "valve 6 stays closed whatever its command"),
    "valve-stuck-open": Kind("valve", "valve 6 stays fully open whatever its command"),
    "supply-sag": Kind("supply", "supply voltage drops", "voltage in V", 8.0, 6.0, 12.0),
    "brown-out": Kind("supply", "actuator supply lost (motor and valve 6 unpowered)",
                      "duration in s", 0.05, 0.0, 10.0),
    "leak": Kind("hydraulic", "external leak in one circuit",
                 "leak flow at 10 MPa in cm^3/s", 2.0, 0.0, 100.0),
    "controller-loss": Kind("controller", "no more commands reach the unit"),
}


@dataclass(frozen=True)
class Fault:
    """A fault of ``kind`` from ``t_s`` (s); ``arg`` in the kind's unit, None for its default."""

    kind: str
    t_s: float
    arg: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r}; known: {', '.join(KINDS)}")
        if not (math.isfinite(self.t_s) and self.t_s >= 0.0):
            raise ValueError(f"fault {self.kind}: the time must be a number of seconds >= 0, "
                             f"got {self.t_s!r}")
        k = KINDS[self.kind]
        if self.arg is not None:
            if k.arg_what is None:
                raise ValueError(f"fault {self.kind} takes no argument; write {self.kind}@T_S")
            if not (math.isfinite(self.arg) and k.lo < self.arg <= k.hi):
                raise ValueError(f"fault {self.kind}: the argument ({k.arg_what}) must lie in "
                                 f"({k.lo:g}, {k.hi:g}], got {self.arg!r}")

    @property
    def value(self) -> float:
        """The argument, or the kind's default (``nan`` for kinds without one)."""
        if self.arg is not None:
            return self.arg
        d = KINDS[self.kind].default
        return math.nan if d is None else d

    @property
    def spec(self) -> str:
        """The fault as ``KIND@T_S[:ARG]``."""
        return f"{self.kind}@{self.t_s:g}" + ("" if self.arg is None else f":{self.arg:g}")


def parse_fault(text: str) -> Fault:
    """Parse ``KIND@T_S[:ARG]``; a ``ValueError`` says what is wrong and how to write it."""
    form = "write KIND@T_S or KIND@T_S:ARG, for example sensor-offset@1.0:0.5"
    kind, at, rest = text.strip().partition("@")
    if not at or not kind:
        raise ValueError(f"fault {text!r}: no '@'; {form}")
    t_text, colon, arg_text = rest.partition(":")
    try:
        t_s = float(t_text)
    except ValueError:
        raise ValueError(f"fault {text!r}: the time {t_text!r} is not a number of seconds; "
                         f"{form}") from None
    arg = None
    if colon:
        try:
            arg = float(arg_text)
        except ValueError:
            raise ValueError(f"fault {text!r}: the argument {arg_text!r} is not a number; "
                             f"{form}") from None
    return Fault(kind, t_s, arg)
