"""Hammerstein input maps ``u = f(v)`` and their inverses (eq 9, Figures 5-6),
and the pressurising stage's Wiener output map ``z = g(y)`` (docs/model.md §26).

``v`` is the PWM actually applied, ``u`` the linearised input the controllers
work with; a controller computes ``u`` and applies ``v = f^-1(u)``. A map is
monotone piecewise-linear with ``f(0) = 0`` and ``f(1) = 1``: flat at zero over a
dead zone, flat at one over a saturation.

The output map (:class:`OutputMap`) takes the pressure ``y`` (MPa) to the
coordinate ``z`` (MPa) in which the pump stage is linear: for a caliper that is
soft at low pressure (pad gap, seals) ``z`` is proportional to the fluid
volume taken up, ``g(y) = y + a psi (1 - exp(-y/psi))``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from ehb.jit import jitable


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


#: Newton iterations of the output map's inverse (it converges from below in < 10)
_INVERSE_ITERATIONS = 40


@jitable
def output_z(a: float, psi: float, y: float) -> float:
    """``z = g(y) = y + a psi (1 - exp(-y/psi))``; below 0 the tangent at 0, ``(1 + a) y``."""
    if a == 0.0:
        return y
    if y <= 0.0:
        return (1.0 + a) * y
    return y + a * psi * (1.0 - math.exp(-y / psi))


@jitable
def output_slope(a: float, psi: float, y: float) -> float:
    """``dz/dy = 1 + a exp(-y/psi)`` (``1 + a`` below 0)."""
    if a == 0.0:
        return 1.0
    if y <= 0.0:
        return 1.0 + a
    return 1.0 + a * math.exp(-y / psi)


@jitable
def output_y(a: float, psi: float, z: float) -> float:
    """``y = g^-1(z)``, by Newton's method from ``z / (1 + a)``.

    ``g`` is increasing and concave for ``y > 0`` with ``y <= g(y) <= (1 + a) y``,
    so the root lies in ``[z/(1 + a), z]`` and Newton's iterates from the left end
    rise to it without overshooting.
    """
    if a == 0.0:
        return z
    if z <= 0.0:
        return z / (1.0 + a)
    y = z / (1.0 + a)
    for _ in range(_INVERSE_ITERATIONS):
        e = math.exp(-y / psi)
        step = (y + a * psi * (1.0 - e) - z) / (1.0 + a * e)
        y -= step
        if abs(step) <= 1e-15 * (1.0 + abs(y)):
            break
    return y


def output_params(g: OutputMap | None) -> tuple[float, float]:
    """``(a, psi_mpa)`` of ``g`` as the compiled twins take them; ``(0.0, 1.0)``, the
    identity, for ``None``."""
    return (0.0, 1.0) if g is None else (float(g.a), float(g.psi_mpa))


@dataclass(frozen=True)
class OutputMap:
    """The pressurising stage's static output map ``z = g(y)`` (Hammerstein-Wiener).

    ``g(y) = y + a psi (1 - exp(-y/psi))`` for ``y >= 0`` (its tangent below),
    increasing: ``g'(y) = 1 + a exp(-y/psi)``, ``1 + a`` times steeper at 0 than
    at high pressure. ``a = 0`` is the identity (the paper's linear stage). The
    identified ARX model works on ``z``; the GPC takes the measurement and the
    reference through ``g``; ``inverse`` gives the pressure of a ``z``.

    Parameters
    ----------
    a : float
        The extra low-pressure compliance, a multiple of the high-pressure one (>= 0).
    psi_mpa : float
        The pressure over which it fades (> 0), MPa.

    Examples
    --------
    >>> g = OutputMap(1.0, 0.5)
    >>> round(float(g.inverse(g(3.0))), 12)
    3.0
    """

    a: float = 0.0
    psi_mpa: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.a) and self.a >= 0.0):
            raise ValueError(f"output map: a must be a finite number >= 0, got {self.a!r}")
        if not (math.isfinite(self.psi_mpa) and self.psi_mpa > 0.0):
            raise ValueError(f"output map: psi_mpa must be a finite number > 0, "
                             f"got {self.psi_mpa!r}")

    @property
    def identity(self) -> bool:
        """True for ``a = 0``: ``z = y``."""
        return self.a == 0.0

    def __call__(self, y: float | np.ndarray) -> np.ndarray:
        """``z = g(y)`` elementwise."""
        y = np.asarray(y, dtype=float)
        if self.a == 0.0:
            return y.copy()
        a, psi = self.a, self.psi_mpa
        with np.errstate(over="ignore"):
            soft = y + a * psi * (1.0 - np.exp(-np.maximum(y, 0.0) / psi))
        return np.where(y > 0.0, soft, (1.0 + a) * y)

    def slope(self, y: float | np.ndarray) -> np.ndarray:
        """``g'(y)`` elementwise."""
        y = np.asarray(y, dtype=float)
        return 1.0 + self.a * np.exp(-np.maximum(y, 0.0) / self.psi_mpa)

    def inverse(self, z: float | np.ndarray) -> np.ndarray:
        """``y = g^-1(z)`` elementwise (:func:`output_y`)."""
        z = np.asarray(z, dtype=float)
        a, psi = self.a, self.psi_mpa
        if a == 0.0:
            return z.copy()
        zp = np.maximum(z, 0.0)
        y = zp / (1.0 + a)
        for _ in range(_INVERSE_ITERATIONS):          # as output_y, all at once
            e = np.exp(-y / psi)
            step = (y + a * psi * (1.0 - e) - zp) / (1.0 + a * e)
            y = y - step
            if np.all(np.abs(step) <= 1e-15 * (1.0 + np.abs(y))):
                break
        return np.where(z > 0.0, y, z / (1.0 + a))

    def scalar(self, y: float) -> float:
        """Fast scalar ``g(y)`` for controllers (the same values as ``__call__``)."""
        return output_z(self.a, self.psi_mpa, y)

    def slope_scalar(self, y: float) -> float:
        """Fast scalar ``g'(y)``."""
        return output_slope(self.a, self.psi_mpa, y)
