"""The plant's inner integration step, written once for numba and plain Python.

One call advances the plant by ``n_ticks`` plant ticks at constant PWM commands,
each tick split into ``n_sub`` substeps of length ``h``. Per substep:

* motor (eq 1) and pump (eq 2): semi-implicit Euler on the speed ``w`` with the
  back-EMF damping implicit; static (breakaway) and Coulomb friction; the rotor
  sticks at ``w = 0`` until ``Cemf*Im`` exceeds breakaway plus the pump load.
  A half-bridge drive (default, eq 1 as printed) lets the current reverse and
  brake the motor; a single-switch drive (``drive_quadrants = 1``) clamps it at
  zero, so the motor coasts when the PWM drops.
* brake tube (eq 3): pump flow reaches the hose node after the tube and pad-gap
  delays (ring buffer, whole substeps). The paper's eq 5 delays the flow *into*
  the wheel cylinder; a pure delay on that pressure-driven flow is a delayed
  feedback loop, unstable with a stiff hose, so we delay the pump flow instead:
  the same input-to-pressure dead time (inferred, see NOTES.md §2).
* valve 6 (eq 6): a PWM carrier of ``n_period`` substeps; the duty is latched at
  each period start (a timer's shadow register), a zero command switches off at
  once. The coil current is integrated exactly for the piecewise-constant
  voltage; the armature engages above the pull-in and releases below the
  drop-out current (hysteresis) and travels at a finite stroke speed. Its effect
  on the circuit is delayed by the tube delay (the release wave travels the tube).
* hose node ``pH`` and wheel cylinder ``y`` (eqs 4, 5, 7): a linear 2x2 backward
  Euler step, with the orifice flow ``Kv*x*pH^theta`` linearised as a secant
  conductance. It is an M-matrix, so pressures stay non-negative for any input.

State vector ``X`` (see ``S_*``), packed parameters ``P`` (see ``P_*``), output
rows ``O_*`` written into ``out[row0 + k, :]`` for tick ``k`` (end-of-tick values
for states, tick means for current, power and flow).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

# packed parameter indices
(P_VS, P_RM, P_CE, P_KF, P_TC, P_TB, P_JM, P_D, P_ETA, P_KPL, P_RT, P_RH, P_CH,
 P_CW, P_KLW, P_PVNL, P_VSOFT, P_PSOFT, P_KV, P_THETA, P_TAUC, P_IPULL, P_IDROP,
 P_TOPEN, P_TCLOSE, P_PCOIL, P_H, P_NSUB, P_NPERIOD, P_NDQ, P_NDX, P_QUAD) = range(32)
N_P = 32

# state indices
(S_W, S_PH, S_Y, S_I, S_X, S_STUCK, S_DUTY, S_KC, S_EMOT, S_EVAL, S_WHYD, S_IQ, S_IX,
 S_ENG) = range(14)
N_S = 14

# output columns
O_Y, O_PH, O_W, O_IM, O_PMOT, O_PVAL, O_X, O_QP = range(8)
N_O = 8


def _advance(P: Any, X: Any, bufq: Any, bufx: Any, um: float, uv: float,
             n_ticks: int, out: Any, row0: int) -> None:  # pragma: no cover - jit
    Vs = P[P_VS]
    Rm = P[P_RM]
    Ce = P[P_CE]
    kf = P[P_KF]
    Tc = P[P_TC]
    Tb = P[P_TB]
    Jm = P[P_JM]
    D = P[P_D]
    eta = P[P_ETA]
    kpl = P[P_KPL]
    RT = P[P_RT]
    RH = P[P_RH]
    Ch = P[P_CH]
    Cw_lin = P[P_CW]
    klw = P[P_KLW]
    pv_nl = P[P_PVNL] > 0.5
    Vsoft = P[P_VSOFT]
    psoft = P[P_PSOFT]
    Kv = P[P_KV]
    theta = P[P_THETA]
    tauc = P[P_TAUC]
    ipull = P[P_IPULL]
    idrop = P[P_IDROP]
    topen = P[P_TOPEN]
    tclose = P[P_TCLOSE]
    Pcoil = P[P_PCOIL]
    h = P[P_H]
    n_sub = int(P[P_NSUB])
    n_period = int(P[P_NPERIOD])
    ndq = int(P[P_NDQ])
    ndx = int(P[P_NDX])
    two_q = P[P_QUAD] > 1.5           # half-bridge: the current may reverse (eq 1)

    Tv = n_period * h
    Eh = math.exp(-h / tauc)
    c = 1.0 / RH
    a = Ch / h
    V = Vs * um                       # PWM-averaged armature voltage (20 kHz class carrier)
    bm = kf + Ce * Ce / Rm            # viscous + back-EMF damping while conducting

    w = X[S_W]
    pH = X[S_PH]
    y = X[S_Y]
    i = X[S_I]
    x = X[S_X]
    stuck = X[S_STUCK] > 0.5
    duty = X[S_DUTY]
    kc = int(X[S_KC])
    iq = int(X[S_IQ])
    ix = int(X[S_IX])
    engaged = X[S_ENG] > 0.5
    Emot = X[S_EMOT]
    Eval = X[S_EVAL]
    Whyd = X[S_WHYD]

    for k in range(n_ticks):
        sum_im = 0.0
        sum_pm = 0.0
        sum_pv = 0.0
        sum_qp = 0.0
        for _ in range(n_sub):
            # ---- motor and pump (eqs 1-2) ----
            # pTi = pH + RT*q,  q = D*w - kleak*pTi   (eq 2-3, pump node of no volume)
            pTi = (pH + RT * D * w) / (1.0 + RT * kpl)
            q = D * w - kpl * pTi
            if q < 0.0:                # outlet check valve closed
                q = 0.0
                pTi = pH
            Tload = D * pTi / eta       # Tload = D*pTi/eta_mech   (eq 2)
            if stuck:
                Im_stall = V / Rm
                if Ce * Im_stall > Tb + Tload:
                    stuck = False
            if stuck:
                w = 0.0
            else:
                if two_q or V > Ce * w:
                    # Jm dw/dt = Cemf*(V - Cemf*w)/Rm - kfric*w - Tc - Tload   (eq 1)
                    w = (Jm * w + h * (Ce * V / Rm - Tc - Tload)) / (Jm + h * bm)
                else:
                    w = (Jm * w - h * (Tc + Tload)) / (Jm + h * kf)
                if w <= 0.0:
                    w = 0.0
                    stuck = True
            Im = (V - Ce * w) / Rm
            if Im < 0.0 and not two_q:
                Im = 0.0
            q = D * w - kpl * pTi
            if q < 0.0:
                q = 0.0
            Emot += V * Im * h
            Whyd += pTi * q * h
            sum_im += Im
            sum_pm += V * Im
            sum_qp += q
            # ---- tube and pad-gap delay (eqs 3, 5) ----
            if ndq > 0:
                q_arr = bufq[iq]
                bufq[iq] = q
                iq += 1
                if iq == ndq:
                    iq = 0
            else:
                q_arr = q
            # ---- valve 6: carrier, coil, armature (eq 6) ----
            if kc == 0:
                duty = uv              # latched at the period start
            if uv == 0.0:
                duty = 0.0             # switching off needs no wait
            on = (duty * Tv - kc * h) / h
            if on >= 1.0:
                i = 1.0 + (i - 1.0) * Eh
                on = 1.0
            elif on <= 0.0:
                i = i * Eh
                on = 0.0
            else:
                t1 = on * h
                i = 1.0 + (i - 1.0) * math.exp(-t1 / tauc)
                i = i * math.exp(-(h - t1) / tauc)
            sum_pv += Pcoil * on
            Eval += Pcoil * on * h
            kc += 1
            if kc == n_period:
                kc = 0
            if i >= ipull:
                engaged = True
            elif i <= idrop:
                engaged = False
            if engaged:
                x = min(1.0, x + h / topen)
            else:
                x = max(0.0, x - h / tclose)
            if ndx > 0:
                x_eff = bufx[ix]
                bufx[ix] = x
                ix += 1
                if ix == ndx:
                    ix = 0
            else:
                x_eff = x
            # ---- hose node and wheel cylinder (eqs 4, 5, 7), backward Euler ----
            Cw = Cw_lin
            if pv_nl:
                Cw += Vsoft / psoft * math.exp(-y / psoft)
            # orifice Q = Cv*av*x*pH^theta as conductance g*pH   (eq 6)
            g = Kv * x_eff * max(pH, 1.0) ** (theta - 1.0) if x_eff > 0.0 else 0.0
            b = Cw / h
            A11 = a + c + g
            A22 = b + c + klw
            r1 = a * pH + q_arr
            r2 = b * y
            det = A11 * A22 - c * c
            pH = (r1 * A22 + c * r2) / det
            y = (A11 * r2 + c * r1) / det
        row = row0 + k
        out[row, O_Y] = y
        out[row, O_PH] = pH
        out[row, O_W] = w
        out[row, O_IM] = sum_im / n_sub
        out[row, O_PMOT] = sum_pm / n_sub
        out[row, O_PVAL] = sum_pv / n_sub
        out[row, O_X] = x
        out[row, O_QP] = sum_qp / n_sub

    X[S_W] = w
    X[S_PH] = pH
    X[S_Y] = y
    X[S_I] = i
    X[S_X] = x
    X[S_STUCK] = 1.0 if stuck else 0.0
    X[S_DUTY] = duty
    X[S_KC] = kc
    X[S_IQ] = iq
    X[S_IX] = ix
    X[S_ENG] = 1.0 if engaged else 0.0
    X[S_EMOT] = Emot
    X[S_EVAL] = Eval
    X[S_WHYD] = Whyd


advance_py = _advance


def _compile() -> Any:
    if os.environ.get("EHB_NO_NUMBA", "") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    return numba.njit(cache=True, nogil=True)(_advance)


advance_jit = _compile()
#: the fastest available implementation: numba when present, else plain Python
advance = advance_jit if advance_jit is not None else advance_py
HAVE_NUMBA = advance_jit is not None


def empty_outputs(n_ticks: int) -> np.ndarray:
    """An output buffer for ``n_ticks`` ticks."""
    return np.zeros((n_ticks, N_O))
