"""Compiled twins of the motor/valve controller and its channel laws (STYLE habit 14).

The same algorithm as the readable objects, line for line, on the flat arrays
of ``ehb.control.compiled.pack_controller``, so that numba can compile it into
a closed loop (``ehb.sim.compiled``, ``ehb.design.surrogate``):

* :func:`split_step` is ``MotorValveController.step`` (``control/split.py``):
  the eq-40 dead zone (``ErrorDeadZone.mode``, ``marginal``) with the motor
  latch and the ``confirm``-step start confirmation, the valve channel every
  ``valve_every`` steps, the inverse input maps ``f^-1`` (eq 9,
  ``InputMap.inverse_scalar``) and the motor idle PWM at the dead zone;
* :func:`pid_step` is ``PID.step`` (``control/pid.py``), for the motor PID and
  the valve PI on ``ln y``;
* :func:`gpc_step` is ``GPC.step`` on its closed-form path (``Nu <= 2``, no
  preview; ``control/gpc.py``): the T-filter of the past (``y_f = y/T``,
  ``Du_f = Du/T``), the hold start, the box QP of eq 37 in level coordinates
  (``qp.box2`` itself, compiled in), the predicted ramp reference's term, and
  the tracking mode's rows (``GPC._track``, after the designed ones in ``m``);
* :func:`reference_rate` is ``ReferenceRate.update`` (``control/prediction.py``):
  the median of the last differences of the reference, for ``--predict``.

Python's ``sum`` adds floats one by one up to 3.11 and with Neumaier's
compensation from 3.12 on; :func:`py_sum_dot` does what the running
interpreter's ``sum(map(mul, a, b))`` does, so the twins agree bit for bit
on either.

Symbols: ``um``/``uv`` linearised inputs, ``vm``/``vv`` applied PWM duties,
``yp`` the filtered past outputs ``y_f``, ``dup`` the filtered past increments
``Du_f``, ``tt`` T's coefficients after the leading 1.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from ehb.control.compiled import GPC_KIND, MAX_WINDOW, R_DIFFS0, Ch, Sp, St
from ehb.control.gpc import TRACK_LEAVE
from ehb.control.qp import box2
from ehb.control.supervisor import HOLD, MOTOR, VALVE
from ehb.jit import jitable, pmax, pmin
from ehb.maps import output_slope, output_z

#: the GPC's rows' first slots in ``cf``, designed and tracking mode, as plain ints
_PW0, _PU0, _PT0 = int(Ch.PW0), int(Ch.PU0), int(Ch.PT0)
_TPW0, _TPU0, _TPT0 = int(Ch.TPW0), int(Ch.TPU0), int(Ch.TPT0)

#: whether the running interpreter's ``sum`` of floats is compensated (3.12+)
COMPENSATED_SUM = sys.version_info >= (3, 12)


@jitable
def _neumaier(f: float, c: float, x: float) -> tuple[float, float]:
    """One term of Neumaier's compensated sum (CPython 3.12+, Objects/bltinmodule.c)."""
    t = f + x
    if abs(f) >= abs(x):
        c += (f - t) + x
    else:
        c += (x - t) + f
    return t, c


@jitable
def _neumaier_end(f: float, c: float) -> float:
    """The compensated sum's result: the running sum plus its finite correction."""
    if c != 0.0 and math.isfinite(c):
        return f + c
    return f


@jitable
def py_sum_dot(a: Any, row: int, i0: int, b: Any, j0: int, n: int) -> float:
    """``sum(map(mul, a[row, i0:i0+n], b[j0:j0+n]))`` as this interpreter's ``sum`` adds
    (``a`` 2-D, indexed in place: a row view would cost its reference count)."""
    if n == 0:
        return 0.0
    f = 0.0 + a[row, i0] * b[j0]         # sum starts at int 0
    if not COMPENSATED_SUM:
        for i in range(1, n):
            f += a[row, i0 + i] * b[j0 + i]
        return f
    c = 0.0
    for i in range(1, n):
        f, c = _neumaier(f, c, a[row, i0 + i] * b[j0 + i])
    return _neumaier_end(f, c)


@jitable
def py_sum(a: Any, n: int) -> float:
    """``sum(a[:n])`` of floats as this interpreter's ``sum`` adds."""
    if n == 0:
        return 0.0
    f = 0.0 + a[0]
    if not COMPENSATED_SUM:
        for i in range(1, n):
            f += a[i]
        return f
    c = 0.0
    for i in range(1, n):
        f, c = _neumaier(f, c, a[i])
    return _neumaier_end(f, c)


@jitable
def inverse_map(ul: Any, vl: Any, u: float) -> float:
    """``InputMap.inverse_scalar``: ``v = f^-1(u)`` on the map's increasing part (eq 9)."""
    if u <= 0.0:
        return 0.0
    n = ul.shape[0]
    if u >= 1.0:
        return vl[n - 1]
    j = 0                                 # bisect_right(ul, u) - 1: ul[j] <= u < ul[j + 1]
    while j + 1 < n and ul[j + 1] <= u:
        j += 1
    return vl[j] + (u - ul[j]) * (vl[j + 1] - vl[j]) / (ul[j + 1] - ul[j])


@jitable
def channel_reset(cs: Any, h: Any) -> None:
    """``PID.reset`` / ``GPC.reset``: no past, zero integral, ``u_prev = 0``."""
    for i in range(cs.shape[0]):
        cs[i] = 0.0
    for i in range(h.shape[0]):
        h[i] = 0.0


@jitable
def pid_step(cf: Any, cs: Any, setpoint: float, measurement: float) -> float:
    """``PID.step``: derivative on measurement, conditional integration, u in [0, 1]."""
    sign = cf[Ch.SIGN]
    dt = cf[Ch.DT]
    e = sign * (setpoint - measurement)
    # derivative on measurement: -Kd*dy/dt (no kick on reference steps)
    if cs[St.STARTED] == 0.0:
        d = 0.0
    else:
        d = -sign * (measurement - cs[St.U_PREV]) / dt
    cs[St.STARTED] = 1.0
    cs[St.U_PREV] = measurement
    alpha = cf[Ch.ALPHA]
    cs[St.DERIV] = alpha * cs[St.DERIV] + (1.0 - alpha) * d
    p_d = cf[Ch.KP] * e + cf[Ch.KD] * cs[St.DERIV]
    # integral as the sum of Ki*e*dt; no integration while saturated that way
    di = cf[Ch.KI] * e * dt
    u = p_d + cs[St.INTEGRAL] + di
    if not ((u > 1.0 and di > 0.0) or (u < 0.0 and di < 0.0)):
        cs[St.INTEGRAL] = pmin(pmax(cs[St.INTEGRAL] + di, -1.0), 1.0)
    return pmin(pmax(p_d + cs[St.INTEGRAL], 0.0), 1.0)


@jitable
def _transform(cf: Any, p: float) -> float:
    if cf[Ch.LOG] != 0.0:
        return math.log(pmax(p, cf[Ch.FLOOR]))
    if cf[Ch.WA] != 0.0:                  # the output map z = g(y) (GPC.output_map)
        return output_z(cf[Ch.WA], cf[Ch.WPSI], p)
    return p


@jitable
def gpc_step(cf: Any, cs: Any, h: Any, m: Any, tt: Any, pressure_ref_mpa: float,
             pressure_mpa: float) -> float:
    """``GPC.step`` on the closed-form path (``Nu <= 2``, no preview); ``u(k)`` in [0, 1]."""
    na1 = int(cf[Ch.NA1])
    nb = int(cf[Ch.NB])
    nt = int(cf[Ch.NT])
    # _observe: the filtered past y_f = y/T
    yt = _transform(cf, pressure_mpa)
    if cs[St.STARTED] == 0.0:
        # at rest: a flat past, filtered by T: y_f = y / T(1)
        y0 = yt / (1.0 + py_sum(tt, nt))
        for i in range(na1):
            h[i] = y0
        cs[St.STARTED] = 1.0
        if cf[Ch.HOLD] != 0.0 and cf[Ch.GAIN] > 0.0:
            # hold start: the past input that holds y behind the check valves
            cs[St.U_PREV] = pmin(pmax(yt / cf[Ch.GAIN], 0.0), 1.0)
    else:
        # y_f(k) = y(k) - t1 y_f(k-1) - t2 y_f(k-2) ...
        for i in range(nt):
            yt -= tt[i] * h[i]
        for i in range(na1 - 1, 0, -1):
            h[i] = h[i - 1]
        h[0] = yt
    up = cs[St.U_PREV]
    # the tracking mode's rows while the reference moves (GPC._track), else the designed
    r0, npw0, npu0, npt0, nlev = 0, _PW0, _PU0, _PT0, cf[Ch.NU]
    if cf[Ch.TRACK] > 0.0:
        # in above the threshold, out below TRACK_LEAVE of it
        on = abs(cs[St.RATE]) > cf[Ch.TRACK] * (TRACK_LEAVE if cs[St.TRACKING] != 0.0
                                                 else 1.0)
        cs[St.TRACKING] = 1.0 if on else 0.0
        if on:
            r0, npw0, npu0, npt0, nlev = int(cf[Ch.NU]), _TPW0, _TPU0, _TPT0, 2.0
    # fv = D'M (G y_f + F2 Du_f - W) - D'H[:, 0] u_prev   (eq 37, level coordinates)
    r = _transform(cf, pressure_ref_mpa)
    fv0 = (py_sum_dot(m, r0, 0, h, 0, na1) + py_sum_dot(m, r0, na1, h, na1, nb)
           - r * cf[npw0] - up * cf[npu0])
    # a predicted ramp reference (GPC._rate): d ln r/dt = rate/r on the log channel
    rate = 0.0
    if cs[St.RATE] != 0.0:
        rate = cs[St.RATE]
        if cf[Ch.LOG] != 0.0:
            rate = rate / pmax(pressure_ref_mpa, cf[Ch.FLOOR])
        elif cf[Ch.WA] != 0.0:            # dz/dt = g'(r) dr/dt
            rate = rate * output_slope(cf[Ch.WA], cf[Ch.WPSI], pressure_ref_mpa)
    if rate != 0.0:
        fv0 -= rate * cf[npt0]
    if nlev == 1.0:
        u = pmin(pmax(-fv0 / cf[Ch.H00], 0.0), 1.0)
    else:
        # PW1, PU1, PT1 follow PW0, PU0, PT0 (and the T- slots theirs); H after them
        fv1 = (py_sum_dot(m, r0 + 1, 0, h, 0, na1) + py_sum_dot(m, r0 + 1, na1, h, na1, nb)
               - r * cf[npw0 + 1] - up * cf[npu0 + 1])
        if rate != 0.0:
            fv1 -= rate * cf[npt0 + 1]
        if r0 == 0:
            u = box2(cf[Ch.H00], cf[Ch.H01], cf[Ch.H11], fv0, fv1)[0]
        else:
            u = box2(cf[Ch.TH00], cf[Ch.TH01], cf[Ch.TH11], fv0, fv1)[0]
    if nb:
        # Du_f(k) = Du(k) - t1 Du_f(k-1) - ...   (Du_f = Du/T)
        duf = u - up
        for i in range(nt):
            duf -= tt[i] * h[na1 + i]
        for i in range(nb - 1, 0, -1):
            h[na1 + i] = h[na1 + i - 1]
        h[na1] = duf
    cs[St.U_PREV] = u
    return u


@jitable
def channel_step(cf: Any, cs: Any, h: Any, m: Any, tt: Any, pressure_ref_mpa: float,
                 pressure_mpa: float) -> float:
    """One step of a channel law (PID/PI or GPC): the linearised input."""
    if cf[Ch.KIND] == GPC_KIND:
        return gpc_step(cf, cs, h, m, tt, pressure_ref_mpa, pressure_mpa)
    if cf[Ch.LOG] != 0.0:                 # ValvePI: the PI on ln y
        f = cf[Ch.FLOOR]
        return pid_step(cf, cs, math.log(pmax(pressure_ref_mpa, f)),
                        math.log(pmax(pressure_mpa, f)))
    return pid_step(cf, cs, pressure_ref_mpa, pressure_mpa)


@jitable
def dead_zone_mode(sf: Any, ref: float, meas: float, previous: int) -> int:
    """``ErrorDeadZone.mode`` (eq 40 with the latch): MOTOR, VALVE or HOLD."""
    e = ref - meas
    if e > pmax(sf[Sp.KM] * ref, sf[Sp.FLOOR]):
        return MOTOR
    if e < -pmax(sf[Sp.KV] * ref, sf[Sp.FLOOR]):
        return VALVE
    if previous == MOTOR and sf[Sp.LATCH_M] != 0.0 and e > 0.0:
        return MOTOR
    if previous == VALVE and sf[Sp.LATCH_V] != 0.0 and e < 0.0:
        return VALVE
    return HOLD


@jitable
def dead_zone_marginal(sf: Any, ref: float, meas: float) -> bool:
    """``ErrorDeadZone.marginal``: the error is below twice the band it crossed."""
    e = abs(ref - meas)
    k = sf[Sp.KM] if ref >= meas else sf[Sp.KV]
    return e < 2.0 * pmax(k * ref, sf[Sp.FLOOR])


@jitable
def reference_rate(sf: Any, ss: Any, pressure_ref_mpa: float) -> float:
    """``ReferenceRate.update``: the median of the last ``window`` differences, clipped."""
    window = int(sf[Sp.WINDOW])
    d0 = R_DIFFS0
    n = int(ss[Sp.R_N])
    if ss[Sp.R_HAS] != 0.0:
        diff = (pressure_ref_mpa - ss[Sp.R_LAST]) / sf[Sp.DT]
        if n == window:                       # drop the oldest (list.pop(0))
            for i in range(n - 1):
                ss[d0 + i] = ss[d0 + i + 1]
            n -= 1
        ss[d0 + n] = diff
        n += 1
        ss[Sp.R_N] = n
    ss[Sp.R_LAST] = pressure_ref_mpa
    ss[Sp.R_HAS] = 1.0
    if n >= 2:
        s0 = d0 + MAX_WINDOW                  # sorted(): insertion sort into the scratch
        for i in range(n):
            x = ss[d0 + i]
            j = i
            while j > 0 and ss[s0 + j - 1] > x:
                ss[s0 + j] = ss[s0 + j - 1]
                j -= 1
            ss[s0 + j] = x
        if n % 2 == 1:
            med = ss[s0 + n // 2]
        else:
            med = 0.5 * (ss[s0 + n // 2 - 1] + ss[s0 + n // 2])
        ss[Sp.R_RATE] = pmin(pmax(med, -sf[Sp.MAX_RATE]), sf[Sp.MAX_RATE])
    return ss[Sp.R_RATE]


@jitable
def split_step(sf: Any, ss: Any,
               mcf: Any, mcs: Any, mh: Any, mm: Any, mtt: Any,
               vcf: Any, vcs: Any, vh: Any, vm: Any, vtt: Any,
               mul: Any, mvl: Any, vul: Any, vvl: Any,
               pressure_ref_mpa: float, pressure_mpa: float) -> tuple[float, float]:
    """``MotorValveController.step``: the applied motor and valve PWM duties."""
    pressure_mpa = pressure_mpa - sf[Sp.ZERO]
    ref_dz = pressure_ref_mpa
    if sf[Sp.PRED] != 0.0:
        # ReferenceRate.update and .lead; the rate goes to both channels (GPC.reference_rate)
        rate = reference_rate(sf, ss, pressure_ref_mpa)
        ref_dz = pmax(pressure_ref_mpa + rate * sf[Sp.LEAD], 0.0)
        mcs[St.RATE] = rate
        vcs[St.RATE] = rate
    prev = int(ss[Sp.MODE])
    mode = dead_zone_mode(sf, ref_dz, pressure_mpa, prev)
    if (mode == HOLD and prev == MOTOR and sf[Sp.PRED] != 0.0 and mcf[Ch.KIND] == GPC_KIND
            and mcf[Ch.TRACK] > 0.0 and ss[Sp.R_RATE] > mcf[Ch.TRACK]):
        mode = MOTOR                  # the tracking mode rides through the hold
    confirm = int(sf[Sp.CONFIRM])
    if mode != prev and mode != HOLD and confirm > 1:
        # a marginal start must be asked for on `confirm` steps in a row
        ss[Sp.ASKS] = ss[Sp.ASKS] + 1.0 if mode == int(ss[Sp.ASKED]) else 1.0
        ss[Sp.ASKED] = mode
        if ss[Sp.ASKS] < confirm and dead_zone_marginal(sf, ref_dz, pressure_mpa):
            mode = prev if prev != MOTOR and prev != VALVE else HOLD
    else:
        ss[Sp.ASKS] = 0.0
        ss[Sp.ASKED] = HOLD
    if mode == MOTOR:
        um = channel_step(mcf, mcs, mh, mm, mtt, pressure_ref_mpa, pressure_mpa)
    else:
        if prev == MOTOR:
            channel_reset(mcs, mh)
        um = 0.0
    if mode == VALVE:
        if int(ss[Sp.K]) % int(sf[Sp.VALVE_EVERY]) == 0:
            ss[Sp.UV] = channel_step(vcf, vcs, vh, vm, vtt, pressure_ref_mpa, pressure_mpa)
    else:
        if prev == VALVE:
            channel_reset(vcs, vh)
        ss[Sp.UV] = 0.0
    ss[Sp.MODE] = mode
    ss[Sp.K] += 1.0
    vmot = inverse_map(mul, mvl, um)
    if mode == MOTOR and um <= 0.0:
        vmot = sf[Sp.V_IDLE]
    return vmot, inverse_map(vul, vvl, ss[Sp.UV])
