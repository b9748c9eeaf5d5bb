"""The plant's inner integration step, written once for numba and plain Python.

One call advances the plant by ``n_ticks`` plant ticks at constant PWM commands,
each tick split into ``n_sub`` substeps of length ``h``. Per substep, one small
function for each part (each compiled into the caller by numba, each plain
Python in ``advance_py``):

* ``pump_node``, ``motor`` (eqs 1-2): semi-implicit Euler on the speed ``w`` with
  the back-EMF damping implicit; static (breakaway) and Coulomb friction; the
  rotor sticks at ``w = 0`` until ``Cemf*Im`` exceeds breakaway plus the pump
  load. A half-bridge drive (default, eq 1 as printed) lets the current
  reverse and brake the motor; a single-switch drive (``drive_quadrants = 1``)
  clamps it at zero, so the motor coasts when the PWM drops.
* ``delay_line``, brake tube (eq 3): pump flow reaches the hose node after the
  tube and pad-gap delays (ring buffer, whole substeps). The paper's eq 5 delays
  the flow *into* the wheel cylinder; a pure delay on that pressure-driven flow
  is a delayed feedback loop, unstable with a stiff hose, so we delay the pump
  flow instead: the same input-to-pressure dead time (inferred, see docs/model.md §4).
* ``valve_coil``, ``armature``, valve 6 (eq 6): a PWM carrier of ``n_period``
  substeps; the duty is latched at each period start (a timer's shadow
  register), a zero command switches off at once. The coil current is
  integrated exactly for the piecewise-constant voltage; the armature engages
  above the pull-in and releases below the drop-out current (hysteresis) and
  travels at a finite stroke speed. Its effect on the circuit is delayed by the
  tube delay (the release wave travels the tube).
* ``hydraulics``, hose node ``pH`` and wheel cylinder ``y`` (eqs 4, 5, 7): a
  linear 2x2 backward Euler step, with the orifice flow ``Kv*x*pH^theta``
  linearised as a secant conductance. It is an M-matrix, so pressures stay
  non-negative for any input.
* ``write_outputs``: one row per tick.

A tick at rest (both commands 0, the rotor stuck, the valve closed with its
coil below pull-in, both delay lines holding only zeros: the state counts the
zeros pushed into each in a row) runs rest substeps: the coil's decay, the
carrier and delay-line positions and the hydraulics only, which is what the
full substeps give there, to the bit (docs/model.md §8).

State vector ``X`` (``layout.State``), packed parameters ``P``
(``layout.Param``), output row ``out[row0 + k, :]`` for tick ``k``
(``layout.Output``: end-of-tick values for states, tick means for current,
power and flow), all SI. Symbols as in ``ehb.plant.layout``.
"""

from __future__ import annotations

import math
from typing import Any

from ehb.jit import USE_NUMBA, jitable
from ehb.plant.layout import Output, Param, State


@jitable
def pump_node(pH: float, w: float, D: float, kpl: float, RTD: float,
              inv_node: float) -> tuple[float, float]:
    """Pump outlet pressure ``pTi`` and delivery ``q`` at speed ``w`` (eqs 2-3);
    ``RTD = RT*D``, ``inv_node = 1/(1 + RT*kleak)``."""
    # pTi = pH + RT*q,  q = D*w - kleak*pTi   (eq 2-3, pump node of no volume)
    pTi = (pH + RTD * w) * inv_node
    q = D * w - kpl * pTi
    if q < 0.0:                # outlet check valve closed
        q = 0.0
        pTi = pH
    return pTi, q


@jitable
def motor_constants(V: float, Rm: float, Ce: float, kf: float, Tc: float, Tb: float,
                    Jm: float, h: float) -> tuple[float, float, float, float, float, float,
                                                   float, float, float, float]:
    """What :func:`motor` needs at armature voltage ``V`` and substep ``h``, worked
    out once per call: ``(V, Ce, Tc, Tb, Jm, h, drive, inv_on, inv_off, inv_R)`` with
    ``drive = Ce*V/Rm - Tc``, ``inv_on = 1/(Jm + h*(kf + Ce^2/Rm))`` (conducting:
    viscous and back-EMF damping), ``inv_off = 1/(Jm + h*kf)`` (coasting),
    ``inv_R = 1/Rm``: the substeps multiply by them rather than divide
    (docs/model.md §8)."""
    inv_R = 1.0 / Rm
    bm = kf + Ce * Ce * inv_R
    return (V, Ce, Tc, Tb, Jm, h, Ce * V * inv_R - Tc, 1.0 / (Jm + h * bm),
            1.0 / (Jm + h * kf), inv_R)


@jitable
def motor(w: float, stuck: bool, Tload: float,
          m: tuple[float, float, float, float, float, float, float, float, float, float],
          two_q: bool) -> tuple[float, bool, float]:
    """One substep of the motor (eq 1) at the constants ``m`` of
    :func:`motor_constants`: new speed, whether it sticks, current."""
    V, Ce, Tc, Tb, Jm, h, drive, inv_on, inv_off, inv_R = m
    if stuck:
        if Ce * (V * inv_R) > Tb + Tload:      # stall torque beats breakaway + load
            stuck = False
    if stuck:
        w = 0.0
    else:
        if two_q or V > Ce * w:
            # Jm dw/dt = Cemf*(V - Cemf*w)/Rm - kfric*w - Tc - Tload   (eq 1)
            w = (Jm * w + h * (drive - Tload)) * inv_on
        else:
            w = (Jm * w - h * (Tc + Tload)) * inv_off
        if w <= 0.0:
            w = 0.0
            stuck = True
    Im = (V - Ce * w) * inv_R
    if Im < 0.0 and not two_q:
        Im = 0.0
    return w, stuck, Im


@jitable
def delay_line(buf: Any, pos: int, n: int, value: float) -> tuple[float, int]:
    """A pure delay of ``n`` substeps (ring buffer ``buf``): push, return the oldest."""
    if n == 0:
        return value, pos
    oldest = buf[pos]
    buf[pos] = value
    pos += 1
    if pos == n:
        pos = 0
    return oldest, pos


@jitable
def valve_coil(i: float, duty: float, kc: int, uv: float, Tv: float, h: float,
               inv_h: float, tauc: float, Eh: float,
               n_period: int) -> tuple[float, float, int, float]:
    """One substep of valve 6's carrier and coil: current, latched duty, carrier
    position, and the fraction ``on`` of the substep the coil was switched on
    (``inv_h = 1/h``)."""
    if kc == 0:
        duty = uv              # latched at the period start
    if uv == 0.0:
        duty = 0.0             # switching off needs no wait
    on = (duty * Tv - kc * h) * inv_h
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
    kc += 1
    if kc == n_period:
        kc = 0
    return i, duty, kc, on


@jitable
def armature(x: float, engaged: bool, i: float, ipull: float, idrop: float, h: float,
             topen: float, tclose: float) -> tuple[float, bool]:
    """One substep of the armature: pull-in/drop-out hysteresis, finite stroke speed."""
    if i >= ipull:
        engaged = True
    elif i <= idrop:
        engaged = False
    if engaged:
        x = min(1.0, x + h / topen)
    else:
        x = max(0.0, x - h / tclose)
    return x, engaged


@jitable
def hydraulics(pH: float, y: float, q_in: float, x_eff: float, a: float, c: float,
               klw: float, inv_h: float, Cw_lin: float, pv_nl: bool, Vsoft: float,
               inv_psoft: float, Kv: float, theta: float) -> tuple[float, float]:
    """Hose node and wheel cylinder (eqs 4, 5, 7), one backward Euler substep
    (``inv_h = 1/h``, ``inv_psoft = 1/psoft``)."""
    Cw = Cw_lin
    if pv_nl:
        Cw += Vsoft * inv_psoft * math.exp(-y * inv_psoft)
    # orifice Q = Cv*av*x*pH^theta as conductance g*pH   (eq 6); pH^(theta-1) as
    # exp((theta-1) ln pH): within a few ulp of pow, at half its cost (docs/model.md §8)
    g = Kv * x_eff * math.exp((theta - 1.0) * math.log(max(pH, 1.0))) if x_eff > 0.0 else 0.0
    b = Cw * inv_h
    A11 = a + c + g
    A22 = b + c + klw
    r1 = a * pH + q_in
    r2 = b * y
    inv_det = 1.0 / (A11 * A22 - c * c)
    return (r1 * A22 + c * r2) * inv_det, (A11 * r2 + c * r1) * inv_det


@jitable
def write_outputs(out: Any, row: int, y: float, pH: float, w: float, x: float,
                  mean_im: float, mean_pm: float, mean_pv: float, mean_qp: float) -> None:
    """One tick's output row: end-of-tick states and tick means."""
    out[row, Output.Y] = y
    out[row, Output.PH] = pH
    out[row, Output.W] = w
    out[row, Output.IM] = mean_im
    out[row, Output.PMOT] = mean_pm
    out[row, Output.PVAL] = mean_pv
    out[row, Output.X] = x
    out[row, Output.QP] = mean_qp


#: take the rest substeps where they apply (the same numbers either way; plain Python
#: reads it at each call, so a test can run the full substeps against them)
REST_PATH = True


def _advance(P: Any, X: Any, bufq: Any, bufx: Any, um: float, uv: float,
             n_ticks: int, out: Any, row0: int) -> None:  # pragma: no cover - jit
    Vs = P[Param.VS]
    Rm = P[Param.RM]
    Ce = P[Param.CE]
    kf = P[Param.KF]
    Tc = P[Param.TC]
    Tb = P[Param.TB]
    Jm = P[Param.JM]
    D = P[Param.D]
    eta = P[Param.ETA]
    kpl = P[Param.KPL]
    RT = P[Param.RT]
    Cw_lin = P[Param.CW]
    klw = P[Param.KLW]
    pv_nl = P[Param.PVNL] > 0.5
    Vsoft = P[Param.VSOFT]
    inv_psoft = 1.0 / P[Param.PSOFT]
    Kv = P[Param.KV]
    theta = P[Param.THETA]
    tauc = P[Param.TAUC]
    ipull = P[Param.IPULL]
    idrop = P[Param.IDROP]
    topen = P[Param.TOPEN]
    tclose = P[Param.TCLOSE]
    Pcoil = P[Param.PCOIL]
    h = P[Param.H]
    n_sub = int(P[Param.NSUB])
    n_period = int(P[Param.NPERIOD])
    ndq = int(P[Param.NDQ])
    ndx = int(P[Param.NDX])
    two_q = P[Param.QUAD] > 1.5       # half-bridge: the current may reverse (eq 1)

    Tv = n_period * h
    inv_h = 1.0 / h
    Eh = math.exp(-h / tauc)
    c = 1.0 / P[Param.RH]
    a = P[Param.CH] * inv_h
    V = Vs * um                       # PWM-averaged armature voltage (20 kHz class carrier)
    mc = motor_constants(V, Rm, Ce, kf, Tc, Tb, Jm, h)
    RTD = RT * D
    inv_node = 1.0 / (1.0 + RT * kpl)
    kload = D / eta                   # Tload = D*pTi/eta_mech   (eq 2)

    w = X[State.W]
    pH = X[State.PH]
    y = X[State.Y]
    i = X[State.I]
    x = X[State.X]
    stuck = X[State.STUCK] > 0.5
    duty = X[State.DUTY]
    kc = int(X[State.KC])
    iq = int(X[State.IQ])
    ix = int(X[State.IX])
    engaged = X[State.ENG] > 0.5
    Emot = X[State.EMOT]
    Eval = X[State.EVAL]
    Whyd = X[State.WHYD]
    zq = int(X[State.ZQ])
    zx = int(X[State.ZX])
    # both commands off: the plant may be at rest (see the rest substeps below)
    off = um == 0.0 and uv == 0.0

    for k in range(n_ticks):
        sum_im = 0.0
        sum_pm = 0.0
        sum_pv = 0.0
        sum_qp = 0.0
        if (off and REST_PATH and stuck and w == 0.0 and x == 0.0 and not engaged
                and i < ipull and zq >= ndq and zx >= ndx):
            # At rest: motor stuck and unpowered, valve closed and its coil below
            # pull-in, both delay lines full of zeros. Then each part of the substep
            # below gives exactly: no flow, no current, no power, the coil decaying,
            # the carrier and the delay lines moving on, the lift at 0; only the
            # hydraulics move. These substeps run just those parts, with the same
            # numbers to the bit (docs/model.md §8); the tick's means are then all zero.
            for _ in range(n_sub):
                i, duty, kc, _on = valve_coil(i, duty, kc, 0.0, Tv, h, inv_h, tauc, Eh,
                                              n_period)
                _q, iq = delay_line(bufq, iq, ndq, 0.0)
                _x, ix = delay_line(bufx, ix, ndx, 0.0)
                pH, y = hydraulics(pH, y, 0.0, 0.0, a, c, klw, inv_h, Cw_lin, pv_nl, Vsoft,
                                   inv_psoft, Kv, theta)
            write_outputs(out, row0 + k, y, pH, w, x, sum_im / n_sub, sum_pm / n_sub,
                          sum_pv / n_sub, sum_qp / n_sub)
            continue
        for _ in range(n_sub):
            # motor and pump (eqs 1-2)
            pTi, q = pump_node(pH, w, D, kpl, RTD, inv_node)
            Tload = kload * pTi         # Tload = D*pTi/eta_mech   (eq 2)
            w, stuck, Im = motor(w, stuck, Tload, mc, two_q)
            q = D * w - kpl * pTi       # the delivery at the new speed
            if q < 0.0:
                q = 0.0
            Emot += V * Im * h
            Whyd += pTi * q * h
            sum_im += Im
            sum_pm += V * Im
            sum_qp += q
            # tube and pad-gap delay (eqs 3, 5)
            q_arr, iq = delay_line(bufq, iq, ndq, q)
            zq = min(zq + 1, ndq) if q == 0.0 else 0
            # valve 6: carrier, coil, armature (eq 6); the tube delays its effect
            i, duty, kc, on = valve_coil(i, duty, kc, uv, Tv, h, inv_h, tauc, Eh, n_period)
            sum_pv += Pcoil * on
            Eval += Pcoil * on * h
            x, engaged = armature(x, engaged, i, ipull, idrop, h, topen, tclose)
            x_eff, ix = delay_line(bufx, ix, ndx, x)
            zx = min(zx + 1, ndx) if x == 0.0 else 0
            # hose node and wheel cylinder (eqs 4, 5, 7), backward Euler
            pH, y = hydraulics(pH, y, q_arr, x_eff, a, c, klw, inv_h, Cw_lin, pv_nl, Vsoft,
                               inv_psoft, Kv, theta)
        write_outputs(out, row0 + k, y, pH, w, x, sum_im / n_sub, sum_pm / n_sub,
                      sum_pv / n_sub, sum_qp / n_sub)

    X[State.W] = w
    X[State.PH] = pH
    X[State.Y] = y
    X[State.I] = i
    X[State.X] = x
    X[State.STUCK] = 1.0 if stuck else 0.0
    X[State.DUTY] = duty
    X[State.KC] = kc
    X[State.IQ] = iq
    X[State.IX] = ix
    X[State.ENG] = 1.0 if engaged else 0.0
    X[State.ZQ] = zq
    X[State.ZX] = zx
    X[State.EMOT] = Emot
    X[State.EVAL] = Eval
    X[State.WHYD] = Whyd


advance_py = _advance


def _compile() -> Any:
    if not USE_NUMBA:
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
