"""Self-tuning GPC: FFRLS updates the channel's model online (docs/model.md §12, §15).

Every step of the active motor channel feeds the regressor
``phi(k) = [-y(k-1), -y(k-2), u(k-1-d), u(k-2-d)]`` and ``y(k)`` to an FFRLS
(``lambda_f = 0.999``, ``theta(0)`` the stored model) and, every
``recompute_every`` accepted updates, the GPC recomputes its predictor from the
new estimate. Safeguards, so that poor excitation, a stuck sensor or a bad
update never destabilise the loop:

* an update needs a contiguous past (after a reset the channel waits), a
  pressure above ``min_pressure_mpa`` and a prior error below ``max_error_mpa``
  (a stuck or jumping sensor gives large errors: they are skipped and counted);
* excitation: nothing is learnt while neither the input nor the output moves;
* the covariance trace is capped (``RLS.trace_max``);
* a candidate model is used only if its poles are real-positive, inside
  ``max_pole_radius``, each within ``pole_band`` of the stored model's, and
  its static gain within ``gain_band`` of the stored gain (the drift a warm or
  aerated fluid and worn pads cause, not more); otherwise the last good model
  stays;
* after ``max_rejections`` rejections in a row the estimator falls back to the
  stored model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.control.gpc import GPC, GPCSettings
from ehb.lti import ARXModel
from ehb.maps import OutputMap
from ehb.rls import FFRLS


@dataclass(frozen=True)
class SelfTuningSettings:
    """Estimator and safeguard settings."""

    lambda_f: float = 0.999
    P0: float = 1e2
    recompute_every: int = 5
    min_pressure_mpa: float = 0.3
    max_error_mpa: float = 0.5
    max_pole_radius: float = 0.999
    gain_band: tuple[float, float] = (0.8, 1.25)
    pole_band: float = 0.035
    max_rejections: int = 50

    def __post_init__(self) -> None:
        if not 0.9 <= self.lambda_f <= 1.0:
            raise ValueError(f"lambda_f must lie in [0.9, 1], got {self.lambda_f!r}")
        if self.recompute_every < 1:
            raise ValueError("recompute_every must be >= 1")
        lo, hi = self.gain_band
        if not 0.0 < lo < 1.0 < hi:
            raise ValueError(f"gain_band must bracket 1, got {self.gain_band!r}")


class SelfTuningGPC(GPC):
    """A GPC channel whose model FFRLS keeps up to date (linear output only)."""

    def __init__(self, model: ARXModel, settings: GPCSettings | None = None,
                 tuning: SelfTuningSettings | None = None,
                 output_map: OutputMap | None = None) -> None:
        self.stored = model
        self.tuning = tuning if tuning is not None else SelfTuningSettings()
        self.estimator = FFRLS(model.theta, lambda_f=self.tuning.lambda_f, P0=self.tuning.P0)
        self.accepted = 0
        self.rejected = 0
        self.skipped = 0
        self._rejections_in_row = 0
        self._since_recompute = 0
        super().__init__(model, settings, output="linear", output_map=output_map)

    def reset(self) -> None:
        """Forget the signal history (not what has been learnt)."""
        super().reset()
        self._hist_y: list[float] = []
        self._hist_u: list[float] = []

    def _valid(self, theta: np.ndarray) -> bool:
        m = self.stored
        cand = ARXModel.from_theta(theta, m.na, m.delay_samples, m.ts_s)
        poles = cand.poles()
        if np.any(np.abs(poles.imag) > 1e-9) or np.any(poles.real <= 0.0):
            return False
        if np.max(np.abs(poles)) >= self.tuning.max_pole_radius:
            return False
        stored = np.sort(self.stored.poles().real)
        if np.any(np.abs(np.sort(poles.real) - stored) > self.tuning.pole_band):
            return False
        if np.sum(cand.b) <= 0.0:
            return False
        lo, hi = self.tuning.gain_band
        ratio = cand.static_gain() / m.static_gain()
        return bool(lo <= ratio <= hi)

    def _learn(self, pressure_mpa: float, y: float) -> None:
        """One FFRLS update on the model's output ``y`` (``z = g(pressure)`` with an
        output map, else the pressure)."""
        m = self.stored
        na, nb, d = m.na, m.nb, m.delay_samples
        hy, hu = self._hist_y, self._hist_u
        if len(hy) < na or len(hu) < nb + d + 1:
            return
        if pressure_mpa < self.tuning.min_pressure_mpa:
            return
        # phi(k) = [-y(k-1) .. -y(k-na), u(k-1-d) .. u(k-nb-d)]
        phi = np.array([-hy[-1 - i] for i in range(na)]
                       + [hu[-1 - d - j] for j in range(nb)])
        moving = abs(y - hy[-1]) > 1e-3 or any(hu[-1 - d - j] != hu[-2 - d - j]
                                               for j in range(nb - 1))
        if not moving and all(v == 0.0 for v in phi[na:]):
            self.skipped += 1
            return
        e = y - float(phi @ self.estimator.theta)
        if abs(e) > self.tuning.max_error_mpa:
            self.skipped += 1
            return
        saved_theta, saved_P = self.estimator.theta.copy(), self.estimator.P.copy()
        self.estimator.update(phi, y)
        if not self._valid(self.estimator.theta):
            self.estimator.theta, self.estimator.P = saved_theta, saved_P
            self.rejected += 1
            self._rejections_in_row += 1
            if self._rejections_in_row >= self.tuning.max_rejections:
                self.estimator.reset()                 # back to the stored model
                self.set_model(self.stored)
                self._rejections_in_row = 0
            return
        self._rejections_in_row = 0
        self.accepted += 1
        self._since_recompute += 1
        if self._since_recompute >= self.tuning.recompute_every:
            self._since_recompute = 0
            self.set_model(ARXModel.from_theta(self.estimator.theta, m.na, d, m.ts_s))

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> float:
        y = self._transform(pressure_mpa)
        self._learn(pressure_mpa, y)
        u = super().step(t_s, pressure_ref_mpa, pressure_mpa)
        self._hist_y.append(y)
        self._hist_u.append(u)
        keep = self.stored.nb + self.stored.delay_samples + 2
        if len(self._hist_u) > keep:
            del self._hist_u[0]
            del self._hist_y[0]
        return u
