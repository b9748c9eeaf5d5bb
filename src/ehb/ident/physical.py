"""The plant's physical parameters fitted to a bench record (grey-box identification).

Not in the paper, which calibrates its physical models (eqs 1-8) on its own
rig and identifies linear Hammerstein-ARX models for control. This fits the
physical model itself to a unit's bench record, so that a controller can
predict with it (``ehb.control.pmpc``): the record's motor and valve PWM are
replayed open loop on ``ehb.plant.Plant`` and the parameters are moved until
the replayed pressure, as the sensor would show it, meets the recorded one
in the least-squares sense (``scipy.optimize.least_squares``, trust-region
reflective, within bounds).

The parameters are the physical quantities in which units differ, the ones
``ehb.plant.family`` varies, through the same laws (``params_for``): the fluid
temperature (viscosity of the line and leaks, bulk modulus), the tube's and
the pad gap's delays, the motor's resistance, inertia, EMF constant and
friction (breakaway and running), the supply voltage, valve 6's orifice
exponent and flow, the soft P-V law's volume and knee pressure, and the
sensor's zero error. The caliper's P-V law, linear or soft at low pressure,
is a choice of structure: both are fitted and the one with the smaller
residual is kept. Everything else stays at the base set's values (the
calibrated car's by default).

Start: the base set (:func:`start_values`), with a fitted delay at 30 ms (the
middle of what real lines show); bounds: :data:`BOUNDS`. The fit is local: a
record whose pressure the model cannot follow ends with a large residual,
which :class:`PhysicalFit` reports (``rms_mpa``).

Symbols: ``y`` wheel pressure (MPa); a record's ``pressure`` is the sensor's
reading (MPa), with its noise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehb.ident.data import Dataset
from ehb.params import PlantParams
from ehb.plant import Plant

#: the fitted parameters: (name, start, low, high, scale of the search); names as in
#: ``ehb.plant.family.FamilySpec``, scales multiply the base set's value
BOUNDS: tuple[tuple[str, float, float, float, float], ...] = (
    ("temperature_c", 20.0, -40.0, 120.0, 30.0),
    ("tube_delay_s", 0.03, 0.002, 0.1, 0.01),
    ("gap_delay_s", 0.03, 0.002, 0.1, 0.01),
    ("motor_resistance_scale", 1.0, 0.5, 2.0, 0.2),
    ("motor_inertia_scale", 1.0, 0.5, 2.0, 0.2),
    ("motor_emf_scale", 1.0, 0.5, 2.0, 0.2),
    ("supply_voltage_v", 12.0, 9.0, 16.0, 1.0),
    ("breakaway_scale", 1.0, 0.5, 2.0, 0.2),
    ("coulomb_scale", 1.0, 0.5, 2.0, 0.2),
    ("orifice_exponent", 0.9, 0.5, 1.0, 0.1),
    ("orifice_flow_scale", 1.0, 0.5, 2.0, 0.2),
    ("pv_soft_volume_m3", 1.0e-6, 0.1e-6, 5.0e-6, 0.5e-6),
    ("pv_soft_pressure_pa", 1.0e6, 0.1e6, 5.0e6, 0.5e6),
    ("sensor_offset_mpa", 0.0, -0.5, 0.5, 0.05),
)
NAMES = tuple(b[0] for b in BOUNDS)


@dataclass(frozen=True)
class PhysicalFitSettings:
    """How the fit runs.

    Parameters
    ----------
    every : int
        The residual takes every ``every``-th sample of the record (the replay
        runs every tick); 5 keeps 200 samples a second.
    max_nfev : int
        Residual evaluations of each least-squares run, at most
        (``least_squares``'s ``max_nfev``; the finite-difference Jacobian's
        evaluations not counted): one run per P-V law, and for the better law,
        where it replays poorly, one from each retry's start (``retry_rms_mpa``).
    pv_laws : tuple of int
        The P-V laws tried: 0 linear, 1 soft at low pressure (docs/model.md §5).
    retry_rms_mpa : float
        Where the better law's fit replays the record worse than this (RMS,
        MPa), that law is fitted again from the best point of the delay grid
        and from an orifice exponent of :data:`ORIFICE_RETRY`, and the best of
        its fits kept; then from a fluid at :data:`TEMPERATURE_RETRY`, kept
        where it replays the record below :data:`RETRY_GAIN` of that.
    """

    every: int = 5
    max_nfev: int = 15
    pv_laws: tuple[int, ...] = (0, 1)
    retry_rms_mpa: float = 0.05

    def __post_init__(self) -> None:
        if int(self.every) != self.every or not 1 <= self.every <= 100:
            raise ValueError(f"every must be a whole number in 1..100, got {self.every!r}")
        if int(self.max_nfev) != self.max_nfev or not 1 <= self.max_nfev <= 10_000:
            raise ValueError(f"max_nfev must be a whole number in 1..10000, got "
                             f"{self.max_nfev!r}")
        if not (math.isfinite(self.retry_rms_mpa) and self.retry_rms_mpa >= 0.0):
            raise ValueError(f"retry_rms_mpa must be a finite RMS >= 0 MPa, got "
                             f"{self.retry_rms_mpa!r}")
        if not self.pv_laws or any(law not in (0, 1) for law in self.pv_laws):
            raise ValueError(f"pv_laws must name 0 (linear) and/or 1 (soft), got "
                             f"{self.pv_laws!r}")


@dataclass(frozen=True)
class PhysicalFit:
    """A fitted parameter set and how well it replays the record.

    Attributes
    ----------
    params : PlantParams
        The base set with the fitted values (sensor noise 0; its zero error
        the fitted one).
    values : dict
        The fitted values by name (:data:`NAMES`, plus ``pv_nonlinear``), to 6
        significant digits (so are the RMS values).
    rms_mpa : float
        RMS of the replayed reading against the record's (MPa); the sensor's
        noise is in it.
    rms_by_law : dict
        The same for each P-V law tried (0 linear, 1 soft).
    """

    params: PlantParams
    values: dict[str, float]
    rms_mpa: float
    rms_by_law: dict[int, float]


def replay(params: PlantParams, ds: Dataset) -> np.ndarray:
    """The true pressure (MPa) of ``params``' plant driven by the record's commands.

    Row ``k`` is the pressure at ``t[k]``, as the bench records it: before
    tick ``k``, which runs with ``motor_pwm[k]`` and ``valve_pwm[k]``; from
    rest at 0 MPa. The record's runs of equal commands are the steps of a bench
    plan, run as the virtual bench runs its own (``ehb.ident.bench``: one
    compiled call).
    """
    from ehb.ident.bench import run_steps

    um, uv = np.asarray(ds.motor_pwm, float), np.asarray(ds.valve_pwm, float)
    change = np.flatnonzero((np.diff(um) != 0) | (np.diff(uv) != 0)) + 1
    edges = np.concatenate([[0], change, [len(um)]])
    y = run_steps(Plant(params), um[edges[:-1]], uv[edges[:-1]], np.diff(edges))
    return y[:-1]


def start_values(base: PlantParams | None = None) -> dict[str, float]:
    """The values of :data:`NAMES` (and ``pv_nonlinear``) that give back ``base``
    through :func:`params_of`: scales 1, the fluid at 20 deg C, and ``base``'s own
    delays, supply voltage, orifice exponent, soft P-V law and sensor zero."""
    b = base if base is not None else PlantParams()
    v = {name: start for name, start, *_ in BOUNDS}
    v.update(tube_delay_s=b.line.tube_delay_s, gap_delay_s=b.wheel.gap_delay_s,
             supply_voltage_v=b.motor.supply_voltage_v, orifice_exponent=b.valve.exponent,
             pv_soft_volume_m3=b.wheel.pv_soft_volume_m3,
             pv_soft_pressure_pa=b.wheel.pv_soft_pressure_pa,
             sensor_offset_mpa=b.sensor.pressure_offset_mpa,
             pv_nonlinear=float(b.wheel.pv_nonlinear))
    return v


def params_of(values: dict[str, float], base: PlantParams | None = None) -> PlantParams:
    """``base`` with the fitted ``values`` (:data:`NAMES` and ``pv_nonlinear``)."""
    from ehb.plant.family import params_for

    draws = dict(values)
    draws["sensor_noise_mpa"] = 0.0
    return params_for(draws, base)


def _at_plant_rate(ds: Dataset, params: PlantParams) -> Dataset:
    """``ds`` checked for a replay, at the plant's tick (a faster record is averaged
    down to it, ``Dataset.resample``); a record the replay cannot use is refused."""
    dt = params.solver.plant_dt_s
    if len(ds.t) < 2:
        raise ValueError("the record has fewer than 2 samples: a physical fit needs the bench "
                         "plan's motor and valve steps (ehb.ident.bench)")
    rate = 1.0 / ds.dt_s
    ratio = dt / ds.dt_s
    if abs(ratio - 1.0) > 1e-3:
        if ratio > 1.0 and abs(ratio - round(ratio)) < 1e-3 * ratio:
            ds = ds.resample(dt)
        else:
            raise ValueError(f"the record is sampled at {rate:g} Hz; the replay runs at the "
                             f"plant's {1.0 / dt:g} Hz: record at {1.0 / dt:g} Hz or a whole "
                             "multiple of it")
    if ds.t[-1] - ds.t[0] < 1.0:
        raise ValueError(f"the record lasts {ds.t[-1] - ds.t[0]:.3g} s: a physical fit needs at "
                         "least 1 s of the bench plan (motor and valve steps; ehb.ident.bench)")
    if not (np.any(ds.motor_pwm > 0.0) and np.any(ds.valve_pwm > 0.0)):
        raise ValueError("the record must run both the motor and valve 6 (the bench plan "
                         "does): one stage alone does not fit the other's parameters")
    return ds


_DELAYS = ("tube_delay_s", "gap_delay_s")
#: the orifice exponent a poor fit starts again from (0.5 turbulent .. 1 laminar)
ORIFICE_RETRY = 0.65
#: the fluid temperatures a poor fit starts again from (C): the start (20 C) is the warm
#: side, where the viscosity changes slowly, and a cold unit's slow flows were taken up
#: there by the motor's and the valve's parameters
TEMPERATURE_RETRY = (-15.0,)
#: a fit from a cold fluid replaces the others only where its residual is below this
#: share of theirs
RETRY_GAIN = 0.8
#: the start's delay grid (s): the total of tube and pad gap, and the tube's share
DELAY_GRID_TOTAL_S = (0.02, 0.035, 0.05, 0.065, 0.08, 0.1, 0.12)
DELAY_GRID_TUBE_SHARE = (0.25, 0.5, 0.75)


def _delay_grid(residual: Any, free: list[str], x0: np.ndarray, sc: np.ndarray,
                zlo: np.ndarray, zhi: np.ndarray, law: int) -> np.ndarray:
    """The start: the other parameters at theirs, the delays at the grid point
    (:data:`DELAY_GRID_TOTAL_S` x :data:`DELAY_GRID_TUBE_SHARE`) that replays
    the record best. A least-squares step cannot find a delay by itself: the
    residual changes with it in whole substeps, and between two starts of the
    motor by little else."""
    z = np.zeros(len(free))
    if not all(n in free for n in _DELAYS):
        return z
    it, ig = free.index("tube_delay_s"), free.index("gap_delay_s")
    best: tuple[float, np.ndarray] | None = None
    for total in DELAY_GRID_TOTAL_S:
        for share in DELAY_GRID_TUBE_SHARE:
            c = z.copy()
            c[it] = (total * share - x0[it]) / sc[it]
            c[ig] = (total * (1.0 - share) - x0[ig]) / sc[ig]
            c = np.clip(c, zlo, zhi)
            cost = float(np.sum(residual(c, law) ** 2))
            if best is None or cost < best[0]:
                best = (cost, c)
    assert best is not None
    return best[1]


def fit_physical(ds: Dataset, base: PlantParams | None = None,
                 settings: PhysicalFitSettings | None = None,
                 names: Sequence[str] = NAMES) -> PhysicalFit:
    """Fit the physical parameters ``names`` to ``ds`` (module notes).

    Parameters
    ----------
    ds : Dataset
        A bench record at the plant's tick (``ehb.ident.bench.run_bench``, or
        a measured one read by ``ehb.ident.data``), from rest at 0 MPa.
    base : PlantParams, optional
        What is not fitted, and the scales' reference (default: the calibrated car).
    settings : PhysicalFitSettings, optional
    names : sequence of str
        A subset of :data:`NAMES`; the others keep their start values.

    Returns
    -------
    PhysicalFit
    """
    from scipy.optimize import least_squares

    base = base if base is not None else PlantParams()
    s = settings if settings is not None else PhysicalFitSettings()
    unknown = [n for n in names if n not in NAMES]
    if unknown:
        raise ValueError(f"unknown physical parameter(s) {unknown}; known: {', '.join(NAMES)}")
    ds = _at_plant_rate(ds, base)
    spec = {b[0]: b[1:] for b in BOUNDS}
    free = [n for n in NAMES if n in names]
    start = start_values(base)
    lo = np.array([spec[n][1] for n in free])
    hi = np.array([spec[n][2] for n in free])
    sc = np.array([spec[n][3] for n in free])
    x0 = np.clip(np.array([start[n] for n in free]), lo, hi)
    for n in _DELAYS:                   # a delay that is fitted starts mid-range
        if n in free:
            x0[free.index(n)] = spec[n][0]
    idx = np.arange(0, len(ds.t), s.every)
    measured = np.asarray(ds.pressure, float)[idx]

    # the search runs in a scaled space about an origin: x = origin + z * sc
    def values_at(z: np.ndarray, law: int, origin: np.ndarray) -> dict[str, float]:
        v = dict(start)
        v.update(zip(free, np.clip(origin + z * sc, lo, hi).tolist(), strict=True))
        v["pv_nonlinear"] = float(law)
        return v

    def residual(z: np.ndarray, law: int, origin: np.ndarray) -> np.ndarray:
        v = values_at(z, law, origin)
        y = replay(params_of(v, base), ds)[idx]
        return np.maximum(y + v["sensor_offset_mpa"], 0.0) - measured

    # finite-difference steps in the scaled space (relative to max(1, |z|)): a delay is
    # a whole number of substeps, so its step spans two (0.5 ms); the others 1e-3 of
    # their scale, wide enough to see past the kinks of breakaway and the check valves
    step = np.array([0.05 if n in _DELAYS else 1e-3 for n in free])

    def fit_from(origin: np.ndarray, law: int,
                 z0: np.ndarray | None = None) -> tuple[float, dict[str, float]]:
        zlo, zhi = (lo - origin) / sc, (hi - origin) / sc
        r = least_squares(residual, np.zeros(len(free)) if z0 is None else z0,
                          args=(law, origin), bounds=(zlo, zhi), method="trf",
                          diff_step=step, max_nfev=s.max_nfev)
        return float(np.sqrt(np.mean(r.fun ** 2))), values_at(r.x, law, origin)

    fits: dict[int, tuple[float, dict[str, float]]] = {}
    for law in s.pv_laws:
        fits[law] = fit_from(x0, law)
    law = min(fits, key=lambda k: (not math.isfinite(fits[k][0]), fits[k][0]))
    if fits[law][0] > s.retry_rms_mpa:
        # a poor replay: start again from the delay grid's best point (a least-squares
        # step cannot move a delay far; searched about the start, whose steps, relative
        # to |z|, are wider there) and from a turbulent orifice (the exponent starts at
        # the laminar end, where a local minimum can hold a turbulent valve)
        zlo, zhi = (lo - x0) / sc, (hi - x0) / sc
        grid = _delay_grid(lambda z, law: residual(z, law, x0), free, x0, sc, zlo, zhi, law)
        def from_start_with(name: str, value: float) -> tuple[float, dict[str, float]]:
            origin = x0.copy()
            origin[free.index(name)] = value
            return fit_from(np.clip(origin, lo, hi), law)

        again = [fit_from(x0, law, grid)]
        if "orifice_exponent" in free:
            again.append(from_start_with("orifice_exponent", ORIFICE_RETRY))
        fits[law] = min([fits[law], *again], key=lambda f: f[0])
        if "temperature_c" in free:
            # a cold fluid is kept where it replays the record clearly better: a
            # slightly lower residual from that far a start is as likely another
            # local minimum
            for temp in TEMPERATURE_RETRY:
                fit = from_start_with("temperature_c", temp)
                if fit[0] < RETRY_GAIN * fits[law][0]:
                    fits[law] = fit
    rms, values = fits[law]
    if not math.isfinite(rms):
        raise ValueError("the physical fit did not converge to a finite residual: check "
                         "that the record's pressure is in MPa and its commands in [0, 1]")
    # to 6 significant digits: the least-squares steps differ in their last bits with
    # the number of BLAS threads (a dask worker runs one), and one record should give
    # one parameter set wherever it is fitted
    values = {k: _sig6(v) for k, v in values.items()}
    return PhysicalFit(params_of(values, base), values, _sig6(rms),
                       {k: _sig6(v[0]) for k, v in fits.items()})


def _sig6(x: float) -> float:
    return float(f"{x:.6g}")
