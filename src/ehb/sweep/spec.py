"""What a sweep runs: parameter distributions, the quasi-random design, the runs.

A sweep spec names plant parameters by their ``ehb params`` names
(``section.name``) with a distribution each, a number of samples, the
maneuvers and controllers, and a seed. The samples come from a seeded
quasi-random design (``scipy.stats.qmc``: Latin hypercube by default, or
scrambled Sobol), so the same spec gives the same parameter sets on every
machine. Every sample is run through every maneuver with every controller.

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
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.stats import norm, qmc

from ehb.control.gpc import NP_MAX, NP_MIN, NU_MAX, NU_MIN, GPCSettings
from ehb.params import PlantParams
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.sim.controllers import CONTROLLERS, MOTOR_GPC, is_gpc
from ehb.sim.maneuvers import MANEUVERS, make_maneuver
from ehb.sweep import DEFAULT_DESIGN, DEFAULT_SEED
from ehb.sweep.modelsource import ModelSource

KINDS = ("uniform", "normal", "choice", "list")
DESIGNS = ("lhs", "sobol")
MANEUVER_NAMES = (*MANEUVERS, *PEDAL_MANEUVERS)
#: at most this many runs in one sweep (a spec that expands past it is a typo)
MAX_RUNS = 10_000_000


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


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its stable id, where it sits in the spec, what it runs."""

    index: int
    run_id: str
    sample: int
    values: tuple[tuple[str, float], ...]
    maneuver: str
    controller: str
    seed: int


@dataclass(frozen=True)
class SweepSpec:
    """A whole sweep; checks itself (ValueError naming the fix).

    Parameters
    ----------
    axes : tuple of Axis
        The swept parameters, in the order given.
    samples : int
        Parameter sets drawn by the design (each crossed with the ``list`` axes).
    maneuvers, controllers : tuple of str
        Names of ``ehb simulate --list``; every set runs each maneuver with
        each controller.
    seed : int
        Seeds the design; sample ``i`` runs with sensor-noise seed ``seed + i``.
    design : str
        ``"lhs"`` (Latin hypercube) or ``"sobol"`` (scrambled Sobol).
    duration_s : float or None
        Length of every run; ``None``: each maneuver's own.
    base : PlantParams
        The parameter set the sampled values replace values of.
    models : ModelSource, optional
        One calibration (model file, controller file) for the GPC of every
        set (``--models``, ``--controller-file``); ``None``: each set's GPC on
        the models identified on it.
    """

    axes: tuple[Axis, ...]
    samples: int
    maneuvers: tuple[str, ...]
    controllers: tuple[str, ...]
    seed: int = DEFAULT_SEED
    design: str = DEFAULT_DESIGN
    duration_s: float | None = None
    base: PlantParams = dataclasses.field(default_factory=PlantParams)
    models: ModelSource | None = None

    def __post_init__(self) -> None:
        names = [a.info.name for a in self.axes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"parameter {sorted(dup)[0]} is swept twice; give it once")
        if isinstance(self.samples, bool) or int(self.samples) != self.samples \
                or self.samples < 1:
            raise ValueError(f"samples must be a whole number >= 1, got {self.samples!r}")
        if not self.maneuvers:
            raise ValueError("give at least one maneuver (--maneuver NAME)")
        if not self.controllers:
            raise ValueError("give at least one controller (--controller NAME)")
        for m in self.maneuvers:
            if m not in MANEUVER_NAMES:
                raise ValueError(f"unknown maneuver {m!r}; known: {', '.join(MANEUVER_NAMES)}")
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise ValueError(f"unknown controller {c!r}; known: {', '.join(CONTROLLERS)}")
        if self.models is not None and not any(is_gpc(c) for c in self.controllers):
            raise ValueError("--models gives the GPC controllers their models; add one "
                             "(--controller gpc-dz) or leave --models out")
        for what, items in (("maneuver", self.maneuvers), ("controller", self.controllers)):
            if len(set(items)) != len(items):
                raise ValueError(f"a {what} is given twice; give each once")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed!r}")
        if self.design not in DESIGNS:
            raise ValueError(f"unknown design {self.design!r}; use {' or '.join(DESIGNS)}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s)
                                                and 0 < self.duration_s <= 3600):
            raise ValueError(f"duration must lie in (0, 3600] s, got {self.duration_s!r}")
        for m in self.maneuvers:
            make_maneuver(m, self.duration_s)      # its own checks of the duration
        if self.n_runs > MAX_RUNS:
            raise ValueError(f"the spec expands to {self.n_runs} runs, more than {MAX_RUNS}; "
                             "use fewer samples, list values, maneuvers or controllers")

    @property
    def n_sets(self) -> int:
        """Parameter sets: samples times every combination of the ``list`` values."""
        n = self.samples
        for a in self.axes:
            if not a.dist.sampled:
                n *= len(a.dist.values)
        return n

    @property
    def n_runs(self) -> int:
        return self.n_sets * len(self.maneuvers) * len(self.controllers)

    def to_dict(self) -> dict[str, Any]:
        """Everything that decides the runs, as plain JSON (``spec.json`` of a sweep)."""
        return {"params": {a.info.name: a.dist.text for a in self.axes},
                "samples": int(self.samples), "maneuvers": list(self.maneuvers),
                "controllers": list(self.controllers), "seed": int(self.seed),
                "design": self.design, "duration_s": self.duration_s,
                "base": self.base.to_toml(),
                # only when given, so the fingerprints of sweeps without it stay as they were
                **({"calibration": self.models.to_dict()} if self.models is not None else {})}

    @property
    def fingerprint(self) -> str:
        """A hash of ``to_dict()``: two specs with the same one run the same runs."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def design_points(self) -> np.ndarray:
        """The design's ``(samples, d)`` coordinates in (0, 1), one column per drawn axis."""
        d = sum(1 for a in self.axes if a.dist.sampled)
        if d == 0:
            return np.zeros((self.samples, 0))
        engine: qmc.QMCEngine
        if self.design == "sobol":
            engine = qmc.Sobol(d, scramble=True, rng=self.seed)
            m = math.ceil(math.log2(self.samples))   # whole Sobol blocks, then the first n
            u = engine.random_base2(m)[: self.samples]
        else:
            engine = qmc.LatinHypercube(d, rng=self.seed)
            u = engine.random(self.samples)
        # strictly inside (0, 1), so normal's ppf stays finite
        return np.clip(u, 1e-12, 1.0 - 1e-12)

    def sample_values(self) -> tuple[np.ndarray, list[str]]:
        """The drawn values ``(samples, d)`` and the notes on clipping."""
        u = self.design_points()
        drawn = [a for a in self.axes if a.dist.sampled]
        x = np.empty_like(u)
        notes = []
        for j, a in enumerate(drawn):
            x[:, j], clipped = a.draw(u[:, j])
            if a.dist.kind == "normal":
                notes.append(f"{a.info.name}: {a.dist.text} is clipped to the valid range "
                             f"[{a.info.lo:g}, {a.info.hi:g}] {a.info.unit} "
                             f"({clipped} of {self.samples} samples clipped)")
        return x, notes

    def runs(self) -> Iterator[Run]:
        """Every run, in a fixed order: set, then maneuver, then controller."""
        x, _ = self.sample_values()
        drawn = [a.info.name for a in self.axes if a.dist.sampled]
        grid = [a for a in self.axes if not a.dist.sampled]
        combos = list(itertools.product(*(a.dist.values for a in grid)))
        fp = self.fingerprint
        index = 0
        for i in range(self.samples):
            for g, combo in enumerate(combos):
                values = dict(zip(drawn, (float(v) for v in x[i]), strict=True))
                values.update(zip((a.info.name for a in grid), combo, strict=True))
                ordered = tuple((a.info.name, values[a.info.name]) for a in self.axes)
                for m in self.maneuvers:
                    for c in self.controllers:
                        key = f"{fp}/{i}/{g}/{m}/{c}"
                        run_id = hashlib.sha256(key.encode()).hexdigest()[:16]
                        yield Run(index, run_id, i * len(combos) + g, ordered, m, c,
                                  self.seed + i)
                        index += 1

    def params_for(self, run: Run) -> PlantParams:
        """The run's parameter set: the base with the sampled values; ValueError if bad."""
        sections: dict[str, dict[str, float]] = {}
        for name, value in run.values:
            info = param_info(name)
            if info.section != "gpc":
                sections.setdefault(info.section, {})[info.field] = (
                    int(value) if info.integer else value)
        return self.base.replace(**sections) if sections else self.base

    def settings_for(self, run: Run) -> GPCSettings | None:
        """The motor GPC's settings of the run's set (``gpc.*`` values over
        ``MOTOR_GPC``, or over the controller file's motor settings), ``None`` if
        the sweep varies none; ValueError if bad."""
        values: dict[str, Any] = {}
        for name, value in run.values:
            info = param_info(name)
            if info.section == "gpc":
                values[info.field] = int(value) if info.integer else value
        if not values:
            return None
        motor = self.models.calibration.motor if self.models is not None else None
        try:
            return dataclasses.replace(motor or MOTOR_GPC, **values)
        except ValueError as exc:
            raise ValueError(f"motor GPC settings: {exc}") from None


def parse_param(text: str) -> Axis:
    """``NAME=DIST`` (``--param``) as an Axis; ValueError naming the fix."""
    name, eq, dist = text.partition("=")
    if not eq or not name.strip() or not dist.strip():
        raise ValueError(f"--param {text!r}: expected NAME=DIST, e.g. "
                         "wheel.bulk_modulus_pa=uniform:1e8:2e8")
    info = param_info(name.strip())
    return Axis(info, Distribution.parse(dist, info))
