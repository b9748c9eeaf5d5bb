"""Hammerstein input maps ``u = f(v)`` and their inverses (eq 9, Figures 5-6).

``v`` is the PWM actually applied, ``u`` the linearised input the controllers
work with; a controller computes ``u`` and applies ``v = f^-1(u)``. A map is
monotone piecewise-linear with ``f(0) = 0`` and ``f(1) = 1``: flat at zero over a
dead zone, flat at one over a saturation.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class InputMap:
    """Monotone piecewise-linear map through breakpoints ``(v[i], u[i])``.

    Parameters
    ----------
    v, u : array_like
        Breakpoints, ``v`` strictly increasing from 0 to 1, ``u`` non-decreasing
        from 0 to 1.
    name : str
        What the map describes, for messages.

    Examples
    --------
    >>> m = InputMap.dead_zone(0.3)
    >>> float(m(0.65)), float(m.inverse(0.5))
    (0.5, 0.65)
    """

    v: np.ndarray
    u: np.ndarray
    name: str = "input map"
    _vi: np.ndarray = field(init=False, repr=False, compare=False)
    _ui: np.ndarray = field(init=False, repr=False, compare=False)
    _vl: list[float] = field(init=False, repr=False, compare=False)
    _ul: list[float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.v, dtype=float)
        u = np.asarray(self.u, dtype=float)
        if v.ndim != 1 or v.shape != u.shape or v.size < 2:
            raise ValueError(f"{self.name}: v and u must be 1-D of the same length >= 2")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(u))):
            raise ValueError(f"{self.name}: breakpoints must be finite")
        if v[0] != 0.0 or v[-1] != 1.0 or np.any(np.diff(v) <= 0):
            raise ValueError(f"{self.name}: v must increase strictly from 0 to 1")
        if u[0] != 0.0 or u[-1] != 1.0 or np.any(np.diff(u) < 0):
            raise ValueError(f"{self.name}: u must be non-decreasing from 0 (f(0) = 0) to 1")
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "u", u)
        # the strictly increasing part, for the inverse: end of the dead zone
        # to start of the saturation
        i0 = int(np.flatnonzero(u == 0.0)[-1])
        i1 = int(np.flatnonzero(u == 1.0)[0])
        object.__setattr__(self, "_vi", v[i0:i1 + 1].copy())
        object.__setattr__(self, "_ui", u[i0:i1 + 1].copy())
        object.__setattr__(self, "_vl", self._vi.tolist())
        object.__setattr__(self, "_ul", self._ui.tolist())

    @classmethod
    def dead_zone(cls, v0: float, v1: float = 1.0, name: str = "input map") -> InputMap:
        """Zero below ``v0``, linear to one at ``v1``, saturated above."""
        if not 0.0 <= v0 < v1 <= 1.0:
            raise ValueError(f"{name}: need 0 <= v0 < v1 <= 1, got v0={v0}, v1={v1}")
        v = [0.0, v0, v1] + ([1.0] if v1 < 1.0 else [])
        u = [0.0, 0.0, 1.0] + ([1.0] if v1 < 1.0 else [])
        if v0 == 0.0:
            v, u = v[1:], u[1:]
        return cls(np.array(v), np.array(u), name)

    @property
    def dead_zone_end(self) -> float:
        """Largest PWM that still gives ``u = 0``."""
        return float(self._vi[0])

    @property
    def running_zero(self) -> float:
        """The PWM where the first rising segment, extended, reaches ``u = 0``.

        For the motor this is the drive that just balances running (Coulomb)
        friction: below the breakaway PWM, so a stopped motor stays stopped,
        while a running one slows as the linear model at ``u = 0`` says.
        """
        vi, ui = self._vi, self._ui
        k = int(np.flatnonzero(ui > 0.0)[0])
        if k + 1 >= ui.size or ui[k + 1] <= ui[k]:
            return float(vi[k - 1]) if k > 0 else float(vi[0])
        slope = (ui[k + 1] - ui[k]) / (vi[k + 1] - vi[k])
        return float(max(0.0, min(vi[k] - ui[k] / slope, vi[k])))

    def __call__(self, v: float | np.ndarray) -> np.ndarray:
        """``u = f(v)``."""
        return np.interp(v, self.v, self.u)

    def inverse(self, u: float | np.ndarray) -> np.ndarray:
        """``v = f^-1(u)``: zero for ``u <= 0``; above, the PWM that gives ``u``.

        Exact on the increasing part, so ``f(f^-1(u)) = u`` for ``u`` in (0, 1].
        """
        u_arr = np.asarray(u, dtype=float)
        v = np.interp(np.clip(u_arr, 0.0, 1.0), self._ui, self._vi)
        return np.where(u_arr > 0.0, v, 0.0)

    def inverse_scalar(self, u: float) -> float:
        """Fast scalar ``f^-1(u)`` for controllers (the same values as ``inverse``)."""
        if u <= 0.0:
            return 0.0
        ul, vl = self._ul, self._vl
        if u >= 1.0:
            return vl[-1]
        j = bisect_right(ul, u) - 1          # ul[j] <= u < ul[j + 1]
        return vl[j] + (u - ul[j]) * (vl[j + 1] - vl[j]) / (ul[j + 1] - ul[j])
