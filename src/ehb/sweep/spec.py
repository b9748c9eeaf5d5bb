"""What a sweep runs: the parameter axes over a quasi-random design, and the runs.

A sweep spec names plant parameters by their ``ehb params`` names
(``section.name``) with a distribution each, a number of samples, the
maneuvers and controllers, and a seed. The samples come from a seeded
quasi-random design (``scipy.stats.qmc``: Latin hypercube by default, or
scrambled Sobol), so the same spec gives the same parameter sets on every
machine. Every sample is run through every maneuver with every controller.

The parameters and their distributions (``NAME=DIST``) are ``ehb.sweep.axes``'s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import qmc

from ehb.control.gpc import GPCSettings
from ehb.params import PlantParams
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.sim.controllers import CONTROLLERS, MOTOR_GPC, is_gpc
from ehb.sim.maneuvers import MANEUVERS, make_maneuver
from ehb.sweep import DEFAULT_DESIGN, DEFAULT_SEED
from ehb.sweep.axes import (  # noqa: F401 - importable from here as before
    GPC_SETTINGS,
    KINDS,
    Axis,
    Distribution,
    ParamInfo,
    param_info,
    parse_param,
)
from ehb.sweep.modelsource import ModelSource

DESIGNS = ("lhs", "sobol")
MANEUVER_NAMES = (*MANEUVERS, *PEDAL_MANEUVERS)
#: at most this many runs in one sweep (a spec that expands past it is a typo)
MAX_RUNS = 10_000_000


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
