"""Reference prediction without preview: the reference's rate from its own recent past.

A driver's pedal (or a vehicle controller's request) gives the reference now,
never its future. A GPC that holds the reference constant over its horizon
lags a moving one by about its dead time plus the plant's rise (0.15 s on the
built-in 0.5 Hz ``sine``). The rate of the reference, taken from its recent
samples, lets the controller predict it over the horizon as a ramp,

    r(k + j) = r(k) + rate(k) * min(j Ts, horizon_s)                       (1)

and lets the dead zone (eq 40) judge the error against the reference a lead
``tau_l`` ahead, ``r(k) + rate(k) * tau_l``, so that the motor starts and
keeps running while the reference rises (two degrees of freedom: the
prediction carries the reference's motion, the feedback removes the error).

The rate is the **median** of the last ``window`` first differences
``(r(k) - r(k-1)) / Ts``, clipped to ``+-max_rate_mpa_s``: a step is one
large difference among small ones, so the median ignores it and a step is not
predicted as a ramp that goes on; a ramp's differences are all alike, so its
rate is exact after ``(window + 1) / 2`` samples. For the pedal maneuvers the
reference already passed the pedal chain (sensor, filter, eq 22), so its rate
is that of the filtered pedal through eq 22's slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PredictionSettings:
    """How the reference's rate is estimated and used.

    Parameters
    ----------
    window : int
        First differences the median is taken of (odd, 1..15; 5 ignores up to
        two jumps).
    lead_s : float
        The dead zone and the channels see the reference this far ahead (s),
        ``r + rate * lead_s``; 0 uses the prediction over the horizon only.
    max_rate_mpa_s : float
        The rate is clipped to this (MPa/s): about what the pump can give.
    horizon_s : float
        The GPC extrapolates the ramp up to this far ahead and holds it after
        (``GPC.set_rate_horizon``): a longer one follows a moving reference
        more closely, a shorter one overshoots less where the reference stops.
    """

    window: int = 5
    lead_s: float = 0.06
    max_rate_mpa_s: float = 60.0
    horizon_s: float = 0.15

    def __post_init__(self) -> None:
        if (int(self.window) != self.window or not 1 <= self.window <= 15
                or self.window % 2 == 0):
            raise ValueError(f"window must be an odd whole number in 1..15, got {self.window!r}")
        if not (math.isfinite(self.lead_s) and 0.0 <= self.lead_s <= 1.0):
            raise ValueError(f"lead_s must lie in [0, 1] s, got {self.lead_s!r}")
        if not (math.isfinite(self.max_rate_mpa_s) and self.max_rate_mpa_s > 0.0):
            raise ValueError(f"max_rate_mpa_s must be > 0, got {self.max_rate_mpa_s!r}")
        if not (math.isfinite(self.horizon_s) and 0.0 <= self.horizon_s <= 5.0):
            raise ValueError(f"horizon_s must lie in [0, 5] s, got {self.horizon_s!r}")


class ReferenceRate:
    """The reference's rate (MPa/s) from its samples every ``dt_s`` (module notes, eq 1).

    Examples
    --------
    >>> rr = ReferenceRate(PredictionSettings(window=3), 0.01)
    >>> [round(rr.update(r), 6) for r in (0.0, 0.1, 0.2, 0.3, 5.3, 5.3)]
    [0.0, 0.0, 10.0, 10.0, 10.0, 10.0]
    """

    def __init__(self, settings: PredictionSettings, dt_s: float) -> None:
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        self.settings = settings
        self.dt_s = dt_s
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None
        self._diffs: list[float] = []
        self.rate = 0.0

    def update(self, pressure_ref_mpa: float) -> float:
        """Take the next sample; return the rate estimate (0 until two differences)."""
        s = self.settings
        if self._last is not None:
            self._diffs.append((pressure_ref_mpa - self._last) / self.dt_s)
            if len(self._diffs) > s.window:
                self._diffs.pop(0)
        self._last = pressure_ref_mpa
        n = len(self._diffs)
        if n >= 2:
            d = sorted(self._diffs)
            med = d[n // 2] if n % 2 else 0.5 * (d[n // 2 - 1] + d[n // 2])
            self.rate = min(max(med, -s.max_rate_mpa_s), s.max_rate_mpa_s)
        return self.rate

    def lead(self, pressure_ref_mpa: float) -> float:
        """The reference ``lead_s`` ahead (never below 0)."""
        return max(pressure_ref_mpa + self.rate * self.settings.lead_s, 0.0)
