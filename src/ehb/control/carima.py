"""The CARIMA predictor of the GPC: Diophantine recursion and prediction matrices (eqs 27-33).

Symbols as in ``ehb.control.gpc`` (docs/model.md §14): ``Atilde = A*Delta``,
``E_j``, ``G_j`` the Diophantine solutions, ``T`` the observer polynomial,
``F1`` the Np x Nu step-response matrix, ``F2`` and ``G`` the free-response
matrices over rows ``j = N1 .. N1 + Np - 1``. ``ehb.control.gpc`` builds its
law on these; they are re-exported there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehb.lti import ARXModel


def _series(num: np.ndarray, den: np.ndarray, n: int) -> np.ndarray:
    """First ``n`` coefficients of the power series ``num/den`` in z^-1 (den monic)."""
    out = np.zeros(n)
    rem = np.zeros(max(n, num.size) + den.size)
    rem[:num.size] = num
    for k in range(n):
        out[k] = rem[k]
        rem[k:k + den.size] -= out[k] * den
    return out


def diophantine(Atilde: np.ndarray, n: int,
                T: np.ndarray | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``E_j`` and ``G_j`` of ``T = Atilde E_j + z^-j G_j`` for j = 1..n (eq 28).

    Recursively: ``E_j`` is the first j terms of ``T/Atilde``, and
    ``G_j = z^j (T - Atilde E_j)``. With ``T = 1`` this is the textbook
    recursion ``E_(j+1) = E_j + G_j[0] z^-j``.
    """
    at = np.asarray(Atilde, dtype=float)
    if at[0] != 1.0:
        raise ValueError("Atilde must be monic")
    t = np.array([1.0]) if T is None else np.asarray(T, dtype=float)
    e_all = _series(t, at, n)
    E, G = [], []
    for j in range(1, n + 1):
        Ej = e_all[:j]
        rest = np.zeros(max(t.size, at.size + j - 1))
        rest[:t.size] += t
        rest[:at.size + j - 1] -= np.convolve(at, Ej)
        Gj = rest[j:]
        E.append(Ej)
        G.append(np.trim_zeros(Gj, "b") if np.any(Gj) else np.zeros(1))
    return E, G


@dataclass(frozen=True)
class Predictor:
    """``Y = F1 DU + F2 DU_f,past + G Y_f,past`` over rows j = N1 .. N1 + Np - 1.

    With the observer polynomial ``T`` the past enters filtered, ``y_f = y/T``
    and ``Du_f = Du/T``; with ``T = 1`` these are the raw past.
    """

    F1: np.ndarray
    F2: np.ndarray
    G: np.ndarray
    N1: int
    T: np.ndarray


def predictor(model: ARXModel, Np: int, Nu: int, N1: int,
              T: np.ndarray | None = None) -> Predictor:
    """The prediction matrices of ``model`` (eq 33) from the Diophantine solution.

    ``T = Atilde E_j + z^-j G_j`` and ``E_j B_full = F1_j T + z^-j F2_j``, so
    ``y(k+j) = G_j y_f(k) + F2_j Du_f(k-1) + F1_j Du(k+j-1)`` (Clarke, Mohtadi
    and Tuffs; Camacho and Bordons, the T polynomial).
    """
    t = np.array([1.0]) if T is None else np.asarray(T, dtype=float)
    Bf = model.B_full()
    at = np.convolve(model.A(), [1.0, -1.0])               # Atilde = A (1 - z^-1)
    nrow = N1 + Np - 1
    E, Gp = diophantine(at, nrow, t)
    rows_G, rows_F2 = [], []
    F1 = np.zeros((Np, Nu))
    for row, j in enumerate(range(N1, N1 + Np)):
        EB = np.convolve(E[j - 1], Bf)                      # E_j B_full
        g_future = _series(EB, t, j + 1)                    # z^0 .. z^-j of E_j B/T
        # E_j B = G'_j T + z^-(j+1) Gamma_j, with G'_j of degree j (Bf has z^-1 first)
        rest = np.zeros(max(EB.size, t.size + j))
        rest[:EB.size] += EB
        rest[:t.size + j] -= np.convolve(g_future, t)
        rows_F2.append(rest[j + 1:])
        rows_G.append(Gp[j - 1])
        # y(k+j) gets g_future[i] Du(k+j-i): the future moves Du(k+m), m = j - i
        for m in range(Nu):
            i = j - m
            if 0 <= i <= j:
                F1[row, m] = g_future[i]
    n2 = max(1, max(r.size for r in rows_F2))
    nG = max(r.size for r in rows_G)
    F2 = np.zeros((Np, n2))
    G = np.zeros((Np, nG))
    for row in range(Np):
        F2[row, :rows_F2[row].size] = rows_F2[row]
        G[row, :rows_G[row].size] = rows_G[row]
    return Predictor(F1, F2, G, N1, t)
