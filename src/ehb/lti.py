"""ARX models ``A(z^-1) y(k) = B(z^-1) u(k-1-d) + xi(k)`` (eqs 13-14, 17).

The linear model that identification produces and the GPC predicts with; it
lives below both (``ehb.ident`` and ``ehb.control`` import it from here).

Symbols: ``a = [a1..a_na]`` (A's coefficients after the leading 1), ``b =
[b0..b_(nb-1)]`` (B's coefficients after the delay), ``d`` the delay in samples
beyond the one sample of ``u(k-1)``, ``ts_s`` the sample time. So

    y(k) = -a1 y(k-1) - ... - a_na y(k-na) + b0 u(k-1-d) + ... + b_(nb-1) u(k-nb-d)

The paper's ``nb = d + 2`` counts the d leading zeros of B too; here ``len(b)``
counts only the coefficients after them (eq 17: ``a = [-1.842, 0.8452]``,
``b = [0.0466, 0.0441]``, ``d = 5``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal


@dataclass(frozen=True)
class ARXModel:
    """A discrete ARX model; arrays are 1-D, ``ts_s`` in seconds."""

    a: np.ndarray
    b: np.ndarray
    delay_samples: int
    ts_s: float

    def __post_init__(self) -> None:
        a = np.atleast_1d(np.asarray(self.a, dtype=float))
        b = np.atleast_1d(np.asarray(self.b, dtype=float))
        if a.ndim != 1 or b.ndim != 1 or b.size < 1:
            raise ValueError("ARX a and b must be 1-D, b with at least one coefficient")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError("ARX coefficients must be finite")
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise ValueError(f"delay_samples must be a whole number >= 0, got {self.delay_samples}")
        if not self.ts_s > 0:
            raise ValueError(f"ts_s must be > 0, got {self.ts_s}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "delay_samples", int(self.delay_samples))

    @property
    def na(self) -> int:
        return int(self.a.size)

    @property
    def nb(self) -> int:
        return int(self.b.size)

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector ``[a1..a_na, b0..b_(nb-1)]`` as estimated."""
        return np.concatenate([self.a, self.b])

    @classmethod
    def from_theta(cls, theta: np.ndarray, na: int, delay_samples: int, ts_s: float) -> ARXModel:
        theta = np.asarray(theta, dtype=float)
        return cls(theta[:na], theta[na:], delay_samples, ts_s)

    # -- polynomials --------------------------------------------------------
    def A(self) -> np.ndarray:
        """``[1, a1, ..., a_na]`` in powers of z^-1."""
        return np.concatenate([[1.0], self.a])

    def B_full(self) -> np.ndarray:
        """B with the input delay, in powers of z^-1: ``z^-(1+d) B(z^-1)``."""
        return np.concatenate([np.zeros(1 + self.delay_samples), self.b])

    def poles(self) -> np.ndarray:
        """Roots of ``z^na A(z^-1)``, largest magnitude first."""
        p = np.roots(self.A()) if self.na else np.zeros(0)
        return p[np.argsort(-np.abs(p))]

    def static_gain(self) -> float:
        """``B(1)/A(1)``: output change per unit input change in steady state."""
        return float(np.sum(self.b) / np.sum(self.A()))

    # -- simulation ---------------------------------------------------------
    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Free-run output for input ``u``, from rest (zero past inputs and outputs)."""
        # y = B_full/A u  (scipy.signal.lfilter, zero initial state)
        return np.asarray(signal.lfilter(self.B_full(), self.A(), np.asarray(u, dtype=float)))

    def predict(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One-step-ahead prediction from measured past outputs.

        ``yhat(k) = -a1 y(k-1) - ... + b0 u(k-1-d) + ...``; the first samples,
        which have no full past, are the measurements themselves.
        """
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        n = y.size
        Bf = self.B_full()
        k0 = max(self.na, Bf.size - 1)
        yhat = y.copy()
        acc = np.zeros(max(0, n - k0))
        for i in range(1, self.na + 1):
            acc -= self.a[i - 1] * y[k0 - i:n - i]
        for j in range(1 + self.delay_samples, Bf.size):
            acc += Bf[j] * u[k0 - j:n - j]
        yhat[k0:] = acc
        return yhat

    def step_response(self, n: int, amplitude: float = 1.0) -> np.ndarray:
        """Output for ``u = amplitude`` from sample 0 on, ``n`` samples."""
        return self.simulate(np.full(n, float(amplitude)))

    # -- conversions ----------------------------------------------------------
    def to_dlti(self) -> signal.TransferFunction:
        """scipy ``TransferFunction`` in z (numerator and denominator in z^-1 order)."""
        # in z^-1 both padded to one length are the z-polynomials times z^m
        num, den = self.B_full(), self.A()
        m = max(num.size, den.size)
        return signal.TransferFunction(np.trim_zeros(np.pad(num, (0, m - num.size)), "f"),
                                       np.pad(den, (0, m - den.size)), dt=self.ts_s)

    def to_control(self) -> Any:
        """python-control ``TransferFunction`` (needs the ``control`` package)."""
        import control

        tf = self.to_dlti()
        return control.tf(tf.num, tf.den, self.ts_s)

    @classmethod
    def from_tf(cls, num: np.ndarray, den: np.ndarray, ts_s: float) -> ARXModel:
        """From a discrete transfer function in z (equal-length or any-length
        coefficient lists, highest power of z first)."""
        num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
        if den.size == 0 or num.size == 0:
            raise ValueError("transfer function needs a non-zero numerator and denominator")
        num, den = num / den[0], den / den[0]
        # cancel common factors z^k (trailing zeros of both)
        tz = min(num.size - np.trim_zeros(num, "b").size, den.size - np.trim_zeros(den, "b").size)
        if tz:
            num, den = num[:-tz], den[:-tz]
        rel = den.size - num.size          # relative degree: u(k - rel) first
        if rel < 1:
            raise ValueError("an ARX model needs a strictly proper transfer function")
        # A's trailing zero coefficients carry no information: drop them
        return cls(np.trim_zeros(den[1:], "b"), num, rel - 1, ts_s)
