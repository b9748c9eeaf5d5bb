"""Driver pedal maneuvers: master-cylinder travel (mm) over time (Figs 12, 24-27).

A profile moves between knots ``(t, travel)`` along half-cosine segments, so
speed is continuous and acceleration bounded, like a foot. The fast maneuvers
follow the paper's Figure 12 and 16 descriptions (pedal starts at 0.7 s, peak
speed about 80 mm/s on release); the slow ones are shaped after Figures 24-27.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PedalProfile:
    """Travel knots; ``travel(t)`` and ``speed(t)`` evaluate the smooth path."""

    t_knots_s: np.ndarray
    travel_knots_mm: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_knots_s, dtype=float)
        d = np.asarray(self.travel_knots_mm, dtype=float)
        if t.ndim != 1 or t.shape != d.shape or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("pedal profile needs increasing knot times and equal lengths")
        if np.any(d < 0) or np.any(d > 25):
            raise ValueError("pedal travel must lie in [0, 25] mm")
        object.__setattr__(self, "t_knots_s", t)
        object.__setattr__(self, "travel_knots_mm", d)

    def _seg(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        tk, dk = self.t_knots_s, self.travel_knots_mm
        j = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        span = tk[j + 1] - tk[j]
        s = np.clip((t - tk[j]) / span, 0.0, 1.0)
        return j, s, span, dk[j + 1] - dk[j]

    def travel(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        j, s, _, dd = self._seg(t)
        return self.travel_knots_mm[j] + dd * 0.5 * (1.0 - np.cos(np.pi * s))

    def speed(self, t_s: np.ndarray) -> np.ndarray:
        """True travel speed (mm/s)."""
        t = np.asarray(t_s, dtype=float)
        j, s, span, dd = self._seg(t)
        inside = (t >= self.t_knots_s[0]) & (t <= self.t_knots_s[-1])
        return np.where(inside, dd * 0.5 * np.pi * np.sin(np.pi * s) / span, 0.0)


def _p(t: list[float], d: list[float]) -> PedalProfile:
    return PedalProfile(np.array(t), np.array(d))


#: name -> (profile, duration_s, description)
PEDAL_MANEUVERS: dict[str, tuple[PedalProfile, float, str]] = {
    "pedal-slow-apply": (_p([0, 1.0, 4.0, 7.0, 8.5, 10.0], [0, 0, 11.0, 11.0, 14.5, 14.5]),
                         10.0, "slow pedal apply to 11 mm, held 4-7 s, then 14.5 mm"),
    "pedal-slow-release": (_p([0, 1.0, 3.0, 4.0, 6.0, 7.0, 9.5, 10.0],
                              [15.0, 15.0, 12.0, 12.0, 8.5, 8.5, 0.0, 0.0]),
                           10.0, "slow pedal release from 15 mm with holds"),
    "pedal-fast-apply": (_p([0, 0.7, 1.2, 3.0], [0, 0, 18.0, 18.0]), 3.0,
                         "panic apply: pedal starts at 0.7 s, 18 mm in 0.5 s"),
    "pedal-fast-release": (_p([0, 1.0, 1.35, 3.0], [18.0, 18.0, 0.0, 0.0]), 3.0,
                           "fast release from 18 mm at up to 80 mm/s"),
    # Figure 16's timing: a stab to 10 mm in 0.09 s, then a push to 18 mm by 1.3 s (below)
    "pedal-panic-apply": (_p([0, 0.7, 0.79, 1.3, 3.0], [0, 0, 10.0, 18.0, 18.0]), 3.0,
                          "panic stab: 10 mm in 0.09 s from 0.7 s, then 18 mm by 1.3 s"),
}
"""``pedal-panic-apply`` is shaped by the timings the paper reports for Figures 15
and 16, since Figure 12(a) gives no numbers: brake assist (eq 24: LD speed above
10 mm/s *and* LD travel above 8 mm) fires at 0.8 s, 0.1 s after the pedal starts,
and stays on until 1.3 s. The LD's speed cannot rise faster than alpha = 100
mm/s^2, so 0.1 s is the earliest it can pass 10 mm/s at all; its travel lags the
raw travel by 1-2 mm in a stab, so the pedal must be near 10 mm by 0.79 s (peak
speed 175 mm/s, faster than the 80 mm/s the paper measured on release). Then it
must keep moving faster than 10 mm/s to about 1.3 s: a push from 10 to 18 mm
over 0.5 s. ``pedal-fast-apply`` (18 mm in one 0.5 s half-cosine) reaches 8 mm
only at 0.93 s, which is why brake assist fires 0.24 s after its start."""
