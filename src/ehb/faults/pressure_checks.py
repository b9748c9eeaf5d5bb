"""The pressure detectors of the fault supervisor (``ehb.faults.monitor``): release,
hold and rise.

:class:`PressureChecks` is the part of :class:`~ehb.faults.monitor.Supervisor`
that judges the measured pressure against what valve 6 and the motor were
commanded to do (module notes of ``ehb.faults.monitor``: **release**, **hold**,
**rise**). It reads the supervisor's histories: the readings ``_y``, the
linearised motor and valve inputs ``_um``, ``_uv`` and the motor duties
``_vm``, one per control period, with its ``settings`` (``MonitorSettings``),
``model`` (eq 17) and ``dt_s``.

Symbols as in ``ehb.faults.monitor``.
"""

from __future__ import annotations

import math

from ehb.faults.thresholds import MonitorSettings
from ehb.lti import ARXModel

#: the rise check: control periods of readings whose slope it judges (0.3 s: a slope of
#: 0.25 MPa/s is six standard deviations of the default sensor's noise over them)
RISE_WINDOW = 30
#: the release check: the pressure must fall by at least this fraction of eq 18's fall
RELEASE_FRACTION = 0.25


def ls_slope(ys: list[float]) -> float:
    """The least-squares slope of ``ys`` against their index (per sample)."""
    n = len(ys)
    mid = (n - 1) / 2.0
    return sum((i - mid) * v for i, v in enumerate(ys)) / (n * (n * n - 1) / 12.0)


def slope_std_per_noise(n: int) -> float:
    """The standard deviation of ``ls_slope`` of ``n`` readings with unit white noise:
    ``1 / sqrt(sum (i - mean)^2) = 1 / sqrt(n (n^2 - 1) / 12)``."""
    return 1.0 / math.sqrt(n * (n * n - 1) / 12.0)


class PressureChecks:
    """The release, hold and rise detectors (module notes), on the supervisor's
    histories."""

    settings: MonitorSettings
    model: ARXModel
    dt_s: float
    _y: list[float]
    _um: list[float]
    _uv: list[float]
    _vm: list[float]

    def _release_missing(self, y: float, margin: float) -> bool:
        """Valve 6 open for the window (after its delay), yet the pressure does not fall."""
        s = self.settings
        W, dv = s.window, s.valve_delay
        if len(self._y) < W + dv + 1:
            return False
        uv = [self._uv[-1 - dv - j] for j in range(W)]
        um = self._um[-W - dv - 1:]
        y0 = self._y[-W]
        if min(uv) <= 0.0 or max(um) > 0.0 or y0 <= 3.0 * s.noise_mpa or y <= 0.0:
            return False
        # d ln y/dt = -(Cv av / C(y)) y^(theta - 1) uv    (eq 39 with the data sheet's
        # orifice law: eq 18's one coefficient averages the pressure dependence away)
        c_ratio = 1.0 + s.soft_ratio * math.exp(-y0 / s.soft_pressure_mpa)      # C(y)/C (§5)
        predicted = -s.fall_per_s * y0 ** (s.fall_exponent - 1.0) / c_ratio * self.dt_s \
            * sum(uv)
        noise = margin / y0
        if predicted > -2.0 * noise:
            return False                               # too small a fall to judge
        return math.log(y / y0) > RELEASE_FRACTION * predicted + noise

    def _hold_moves(self, y: float) -> bool:
        """Valve 6 closed: the pressure cannot fall; motor off too: it cannot rise.

        Behind the pump's check valves and the closed valve only the leak acts
        (docs/model.md §3, §6; time constant two minutes), whatever the motor
        does: the mean of the last ``W`` readings may not lie below the mean of
        the ``W`` before by more than ``6 sigma sqrt(2/W)``, nor above it with the
        motor off (after its delay).
        """
        s = self.settings
        W = s.window
        n = 2 * W
        quiet = max(s.valve_quiet, self.model.delay_samples + self.model.b.size) + n
        if len(self._y) < quiet + 1 or any(u > 0.0 for u in self._uv[-quiet:]):
            return False
        ys = [*self._y[-(n - 1):], y]                # y(k) is appended after the check
        change = sum(ys[W:]) / W - sum(ys[:W]) / W
        bound = 6.0 * s.noise_mpa * math.sqrt(2.0 / W)
        if change < -bound:
            return True                              # the pump cannot lower the pressure
        return change > bound and not any(u > 0.0 for u in self._um[-quiet:])

    def _rises_unpumped(self, y: float) -> bool:
        """With the motor off, the pressure cannot rise, whatever valve 6 does.

        The motor commanded off for ``RISE_WINDOW`` periods, after its delayed
        flow (eq 17's delay and input terms) and ``n_spin`` periods more for the
        rotor's run-down (its half-speed time; the pump's outlet check valve closes
        as it slows): the least-squares slope of the last ``RISE_WINDOW`` readings may not
        exceed ``6 sigma / sqrt(n (n^2 - 1) / 12)`` per period (six standard
        deviations of the slope of ``n`` readings with noise ``sigma``). The leak
        and valve 6 only lower the pressure; a reading that climbs is the sensor's.
        """
        n = RISE_WINDOW
        quiet = self.model.delay_samples + self.model.b.size + self.settings.n_spin + n
        if len(self._vm) < quiet or any(v > 0.0 for v in self._vm[-quiet:]):
            return False
        ys = [*self._y[-(n - 1):], y]                # y(k) is appended after the check
        return ls_slope(ys) > 6.0 * self.settings.noise_mpa * slope_std_per_noise(n)
