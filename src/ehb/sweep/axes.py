"""The parameters a sweep varies, and how each is drawn (``ehb sweep --param NAME=DIST``).

A parameter is named by its ``ehb params`` name (``section.name``), or as
``gpc.Np``, ``gpc.Nu``, ``gpc.gamma`` for the motor GPC's settings
(:func:`param_info`); :func:`parse_param` reads ``NAME=DIST`` into an
:class:`Axis`, whose :meth:`Axis.draw` turns the design's coordinates
(``ehb.sweep.spec``) into values.

Distributions (text form, as on the command line and in a spec file):

``uniform:LO:HI``
    uniform on [LO, HI]; LO < HI, both in the parameter's valid range.
``normal:MEAN:SD``
    normal, MEAN in the valid range, SD > 0; values past the range are
    clipped to it (the sweep says how many).
``choice:A,B,...``
    one of the values per sample, with equal weight, drawn by the design.
``list:A,B,...``
    every sample is run with each of the values (a grid axis, like
    ``--maneuver``).

``gpc.Np``, ``gpc.Nu`` and ``gpc.gamma`` vary the motor GPC's settings (as
``--np``, ``--nu``, ``--gamma`` of ``ehb simulate``) for the GPC controllers;
the other controllers run without them. Whole-number parameters
(``motor.drive_quadrants``, ``wheel.pv_nonlinear``, ``solver.substeps``,
``gpc.Np``, ``gpc.Nu``) take whole numbers: ``uniform`` draws each of LO..HI with
equal weight, ``normal`` is rounded.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import norm

from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN
from ehb.params import PlantParams

KINDS = ("uniform", "normal", "choice", "list")


@dataclass(frozen=True)
class ParamInfo:
    """One plant parameter as ``ehb params`` lists it: name, valid range, unit."""

    name: str
    section: str
    field: str
    lo: float
    hi: float
    unit: str
    integer: bool


#: the motor GPC's settings a sweep can vary, as the section ``gpc`` (what ``--np``,
#: ``--nu``, ``--gamma`` of ``ehb simulate`` set): valid range and whole-number flag.
#: gamma has no upper bound in GPCSettings; a sweep draws it below 1e6.
GPC_SETTINGS: dict[str, tuple[float, float, bool]] = {
    "gpc.Np": (NP_MIN, NP_MAX, True), "gpc.Nu": (NU_MIN, NU_MAX, True),
    "gpc.gamma": (0.0, 1e6, False)}


@lru_cache(maxsize=256)
def param_info(name: str) -> ParamInfo:
    """The parameter called ``name`` (``section.name``); ValueError naming the fix."""
    if name in GPC_SETTINGS:
        lo, hi, whole = GPC_SETTINGS[name]
        return ParamInfo(name, "gpc", name.split(".", 1)[1], float(lo), float(hi), "-", whole)
    base = PlantParams()
    known = [row[0] for row in base.table()]
    if name not in known:
        close = difflib.get_close_matches(name, [*known, *GPC_SETTINGS], n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint} (`ehb params` lists the names; "
                         f"{', '.join(GPC_SETTINGS)} set the motor GPC)")
    section, fname = name.split(".", 1)
    f = next(f for f in dataclasses.fields(getattr(base, section)) if f.name == fname)
    lo, hi = f.metadata["range"]
    return ParamInfo(name, section, fname, float(lo), float(hi), f.metadata["unit"],
                     isinstance(f.default, int) and not isinstance(f.default, float))


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{what}: {text!r} is not a finite number")
    return value


@dataclass(frozen=True)
class Distribution:
    """A parameter's distribution: ``kind`` of ``KINDS`` and its numbers.

    ``a``, ``b``: LO, HI (uniform) or MEAN, SD (normal); ``values``: the
    values of ``choice`` and ``list``.
    """

    kind: str
    a: float = 0.0
    b: float = 0.0
    values: tuple[float, ...] = ()

    @classmethod
    def parse(cls, text: str, info: ParamInfo) -> Distribution:
        """``uniform:LO:HI``, ``normal:MEAN:SD``, ``choice:A,B,..`` or ``list:A,B,..``."""
        what = f"{info.name}={text}"
        kind, _, rest = text.strip().partition(":")
        if kind not in KINDS:
            raise ValueError(f"{what}: unknown distribution {kind!r}; use uniform:LO:HI, "
                             "normal:MEAN:SD, choice:A,B,... or list:A,B,...")
        rng = f"[{info.lo:g}, {info.hi:g}] {info.unit}"
        if kind in ("uniform", "normal"):
            parts = rest.split(":")
            if len(parts) != 2:
                form = "uniform:LO:HI" if kind == "uniform" else "normal:MEAN:SD"
                raise ValueError(f"{what}: expected {form}")
            a, b = (_number(p, what) for p in parts)
            if kind == "uniform":
                if a >= b:
                    raise ValueError(f"{what}: LO ({a:g}) must be below HI ({b:g})")
                if a < info.lo or b > info.hi:
                    raise ValueError(f"{what}: LO and HI must lie in the valid range {rng}")
                if info.integer and (a != int(a) or b != int(b)):
                    raise ValueError(f"{what}: {info.name} is a whole number; give whole "
                                     "LO and HI")
            else:
                if b <= 0:
                    raise ValueError(f"{what}: SD must be > 0, got {b:g}")
                if not info.lo <= a <= info.hi:
                    raise ValueError(f"{what}: MEAN must lie in the valid range {rng}")
            return cls(kind, a, b)
        values = tuple(_number(v, what) for v in rest.split(",") if v.strip())
        if not values:
            raise ValueError(f"{what}: give at least one value, {kind}:A,B,...")
        if len(set(values)) != len(values):
            raise ValueError(f"{what}: the values repeat; give each once")
        bad = [v for v in values if not info.lo <= v <= info.hi]
        if bad:
            raise ValueError(f"{what}: {bad[0]:g} is outside the valid range {rng}")
        if info.integer and any(v != int(v) for v in values):
            raise ValueError(f"{what}: {info.name} is a whole number")
        return cls(kind, values=values)

    @property
    def text(self) -> str:
        """The canonical text form (what ``parse`` reads)."""
        if self.kind in ("uniform", "normal"):
            return f"{self.kind}:{self.a!r}:{self.b!r}"
        return f"{self.kind}:" + ",".join(repr(v) for v in self.values)

    @property
    def sampled(self) -> bool:
        """Drawn by the design (one coordinate of it), not a grid axis."""
        return self.kind != "list"


@dataclass(frozen=True)
class Axis:
    """A swept parameter: what it is and how it is drawn."""

    info: ParamInfo
    dist: Distribution

    def draw(self, u: np.ndarray) -> tuple[np.ndarray, int]:
        """Values for the design's coordinates ``u`` in (0, 1); and how many were clipped."""
        d, info = self.dist, self.info
        if d.kind == "uniform":
            if info.integer:
                # each of LO..HI with equal weight
                k = np.floor(d.a + u * (d.b - d.a + 1.0))
                return np.minimum(k, d.b), 0
            return d.a + u * (d.b - d.a), 0
        if d.kind == "normal":
            x = d.a + d.b * norm.ppf(u)
            if info.integer:
                x = np.round(x)
            clipped = int(np.count_nonzero((x < info.lo) | (x > info.hi)))
            return np.clip(x, info.lo, info.hi), clipped
        # choice: equal weight on each value
        j = np.minimum(np.floor(u * len(d.values)).astype(int), len(d.values) - 1)
        return np.asarray(d.values, dtype=float)[j], 0


def parse_param(text: str) -> Axis:
    """``NAME=DIST`` (``--param``) as an Axis; ValueError naming the fix."""
    name, eq, dist = text.partition("=")
    if not eq or not name.strip() or not dist.strip():
        raise ValueError(f"--param {text!r}: expected NAME=DIST, e.g. "
                         "wheel.bulk_modulus_pa=uniform:1e8:2e8")
    info = param_info(name.strip())
    return Axis(info, Distribution.parse(dist, info))
