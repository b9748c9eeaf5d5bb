"""Reference-pressure maneuvers, named as on the CLI.

A maneuver is a piecewise-linear reference in MPa through knots ``(t, p)``;
two knots at the same time make a jump (the reference is right-continuous).
``slow-apply``, ``slow-release`` and ``track`` are shaped after the paper's
Figures 24-27 and 22 (about 10 s each); the paper prints no numbers for them,
so the knots are our reading of the figures' shapes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ehb.pedal.profiles import PEDAL_MANEUVERS, PedalProfile
from ehb.pedal.reference import GaussianMap


@dataclass(frozen=True)
class Maneuver:
    """A named reference profile.

    Attributes
    ----------
    name : str
        CLI name.
    t_knots_s, p_knots_mpa : ndarray
        Knots of the piecewise-linear reference, times non-decreasing.
    duration_s : float
        Length of the run.
    initial_pressure_mpa : float
        Wheel pressure at t = 0 (the plant starts there, at rest).
    step_time_s, step_target_mpa : float or None
        For step maneuvers: when the step happens and to what pressure.
    pedal : PedalProfile or None
        For pedal maneuvers: the driver's travel; the loop then derives the
        reference through the pedal sensor, filter and eq 22 (the knots hold
        eq 22 of the true travel, for reference only).
    """

    name: str
    t_knots_s: np.ndarray
    p_knots_mpa: np.ndarray
    duration_s: float
    description: str = ""
    initial_pressure_mpa: float = 0.0
    step_time_s: float | None = None
    step_target_mpa: float | None = None
    pedal: PedalProfile | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_knots_s, dtype=float)
        p = np.asarray(self.p_knots_mpa, dtype=float)
        if t.ndim != 1 or t.shape != p.shape or t.size < 1:
            raise ValueError(f"maneuver {self.name}: knots must be 1-D arrays of equal length")
        if np.any(np.diff(t) < 0):
            raise ValueError(f"maneuver {self.name}: knot times must not decrease")
        if np.any(p < 0) or not np.all(np.isfinite(p)):
            raise ValueError(f"maneuver {self.name}: reference pressures must be finite and >= 0")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"maneuver {self.name}: duration must be > 0 s")
        object.__setattr__(self, "t_knots_s", t)
        object.__setattr__(self, "p_knots_mpa", p)

    @property
    def first_event_s(self) -> float:
        """When the maneuver starts to do something: the reference (or, for pedal
        maneuvers, the pedal) first leaves its initial value; 0 if it never does."""
        if self.pedal is not None:
            t, x = self.pedal.t_knots_s, self.pedal.travel_knots_mm
        else:
            t, x = self.t_knots_s, self.p_knots_mpa
        moved = np.flatnonzero(x != x[0])
        return float(t[moved[0] - 1]) if moved.size else 0.0

    @property
    def is_step(self) -> bool:
        return self.step_time_s is not None and self.step_target_mpa is not None

    def reference(self, t_s: np.ndarray) -> np.ndarray:
        """Reference pressure (MPa) at times ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        tk, pk = self.t_knots_s, self.p_knots_mpa
        j = np.searchsorted(tk, t, side="right") - 1   # last knot at or before t
        j = np.clip(j, 0, tk.size - 1)
        nxt = np.minimum(j + 1, tk.size - 1)
        span = tk[nxt] - tk[j]
        frac = np.where(span > 0, (t - tk[j]) / np.where(span > 0, span, 1.0), 0.0)
        r = pk[j] + frac * (pk[nxt] - pk[j])
        r = np.where(t < tk[0], pk[0], r)
        return np.where(t >= tk[-1], pk[-1], r)


#: the ``step`` maneuver's target without ``--target`` (the paper's 8 MPa step, Fig 18)
STEP_TARGET_MPA = 8.0


def step(target_mpa: float = STEP_TARGET_MPA, duration_s: float = 2.0,
         step_time_s: float = 0.1) -> Maneuver:
    """A pressurising step from rest to ``target_mpa`` at ``step_time_s``."""
    if not (math.isfinite(target_mpa) and 0.0 < target_mpa <= 20.0):
        raise ValueError(f"step target must lie in (0, 20] MPa, got {target_mpa!r}")
    return Maneuver("step", np.array([0.0, step_time_s, step_time_s]),
                    np.array([0.0, 0.0, target_mpa]), duration_s,
                    f"{target_mpa:g} MPa pressurising step at t = {step_time_s:g} s (Fig 18)",
                    step_time_s=step_time_s, step_target_mpa=target_mpa)


def _jumps(levels: list[float], t0: float, dwell: float) -> tuple[np.ndarray, np.ndarray]:
    t, p = [0.0], [0.0]
    for i, level in enumerate(levels):
        ti = t0 + i * dwell
        t += [ti, ti]
        p += [p[-1], level]
    return np.array(t), np.array(p)


def staircase(duration_s: float = 10.0) -> Maneuver:
    """Steps up 2-4-6-8 MPa and back down to 0, 1.2 s each."""
    t, p = _jumps([2, 4, 6, 8, 6, 4, 2, 0], 0.5, 1.2)
    return Maneuver("staircase", t, p, duration_s, "steps of 2 MPa up to 8 MPa and down")


def ramp(duration_s: float = 10.0) -> Maneuver:
    """Ramp to 8 MPa in 4 s, hold, ramp back down."""
    return Maneuver("ramp", np.array([0, 0.5, 4.5, 6.0, 9.5]), np.array([0, 0, 8, 8, 0.0]),
                    duration_s, "2 MPa/s ramp to 8 MPa, hold 1.5 s, ramp down")


def sine(duration_s: float = 10.0) -> Maneuver:
    """4 +- 3 MPa at 0.5 Hz after a ramp-in (knots every 10 ms)."""
    # knots from 1 s on even when the run is shorter, so a short run keeps the ramp-in
    t = np.arange(1.0, max(duration_s, 1.0) + 1e-9, 0.01)
    p = 4.0 + 3.0 * np.sin(2 * np.pi * 0.5 * (t - 1.0))
    return Maneuver("sine", np.concatenate([[0.0, 0.5], t]), np.concatenate([[0.0, 0.0], p]),
                    duration_s, "4 +- 3 MPa sine at 0.5 Hz")


def slow_apply(duration_s: float = 10.0) -> Maneuver:
    """A slow pedal apply with a held stretch, shaped after Figures 24 and 26."""
    return Maneuver("slow-apply", np.array([0, 1.0, 2.5, 4.0, 7.0, 8.5, 10.0]),
                    np.array([0, 0, 2.5, 4.5, 4.5, 7.0, 7.0]), duration_s,
                    "slow pedal apply to 4.5 MPa, held 4-7 s, then to 7 MPa")


def slow_release(duration_s: float = 10.0) -> Maneuver:
    """A slow pedal release from 7 MPa in stages, shaped after Figures 25 and 27."""
    return Maneuver("slow-release", np.array([0, 1.0, 3.0, 4.0, 6.0, 7.0, 9.5, 10.0]),
                    np.array([7.0, 7.0, 5.0, 5.0, 3.0, 3.0, 0.0, 0.0]), duration_s,
                    "slow pedal release from 7 MPa with holds at 5 and 3 MPa",
                    initial_pressure_mpa=7.0)


def track(duration_s: float = 10.0) -> Maneuver:
    """Rises, holds and falls over 10 s, shaped after Figure 22."""
    return Maneuver("track",
                    np.array([0, 0.5, 0.6, 2.5, 2.6, 4.5, 4.6, 6.5, 6.6, 8.5, 8.6, 10.0]),
                    np.array([0, 0, 4, 4, 8, 8, 5, 5, 2, 2, 6, 6.0]), duration_s,
                    "steep rises to 4 and 8 MPa, falls to 5 and 2 MPa, rise to 6 MPa")


#: CLI name -> builder taking ``duration_s`` (and ``target_mpa`` for ``step``)
MANEUVERS: dict[str, Callable[..., Maneuver]] = {
    "step": step,
    "staircase": staircase,
    "ramp": ramp,
    "sine": sine,
    "slow-apply": slow_apply,
    "slow-release": slow_release,
    "track": track,
}


def pedal_maneuver(name: str, duration_s: float | None = None) -> Maneuver:
    """A driver-pedal maneuver (Figures 12, 16, 24-27) by name."""
    profile, default_s, text = PEDAL_MANEUVERS[name]
    return profile_maneuver(profile, duration_s if duration_s is not None else default_s,
                            name, text)


def profile_maneuver(profile: PedalProfile, duration_s: float, name: str = "pedal",
                     description: str = "a driver's pedal") -> Maneuver:
    """A maneuver driven by any pedal ``profile``; the reference is eq 22 of its travel."""
    t = np.arange(0.0, duration_s + 1e-9, 0.01)
    ideal = GaussianMap()(profile.travel(t))
    return Maneuver(name, t, ideal, duration_s, description,
                    initial_pressure_mpa=float(ideal[0]), pedal=profile)


def make_maneuver(name: str, duration_s: float | None = None,
                  target_mpa: float | None = None, *, require_event: bool = False) -> Maneuver:
    """Build a maneuver by CLI name; unknown names raise with the list of known ones.

    With ``require_event`` (the CLI's runs), a ``duration_s`` that ends the run
    at or before the maneuver's first event raises ``ValueError``: the run would
    measure nothing.
    """
    m = _make_maneuver(name, duration_s, target_mpa)
    if duration_s is not None and require_event:
        # the event of the maneuver at its own length (a sine cut short has no knots left)
        first = _make_maneuver(name, None, target_mpa).first_event_s
        if duration_s <= first:
            raise ValueError(f"--duration {duration_s:g} s ends the run before the {name} "
                             f"maneuver's first event at {first:g} s; give a longer "
                             "--duration")
    return m


def _make_maneuver(name: str, duration_s: float | None,
                   target_mpa: float | None) -> Maneuver:
    if name in PEDAL_MANEUVERS:
        if target_mpa is not None:
            raise ValueError("--target applies to the step maneuver only")
        if duration_s is not None and not (math.isfinite(duration_s) and 0 < duration_s <= 3600):
            raise ValueError(f"duration must lie in (0, 3600] s, got {duration_s!r}")
        return pedal_maneuver(name, duration_s)
    if name not in MANEUVERS:
        known = [*MANEUVERS, *PEDAL_MANEUVERS]
        raise ValueError(f"unknown maneuver {name!r}; known: {', '.join(known)}")
    kwargs: dict[str, float] = {}
    if duration_s is not None:
        if not (math.isfinite(duration_s) and 0.0 < duration_s <= 3600.0):
            raise ValueError(f"duration must lie in (0, 3600] s, got {duration_s!r}")
        kwargs["duration_s"] = duration_s
    if target_mpa is not None:
        if name != "step":
            raise ValueError("--target applies to the step maneuver only")
        kwargs["target_mpa"] = target_mpa
    return MANEUVERS[name](**kwargs)
