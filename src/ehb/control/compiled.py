"""Compiled twins of the motor/valve controller and its channel laws (STYLE habit 14).

The same algorithm as the readable objects, line for line, on flat arrays so
that numba can compile it into a closed loop (``ehb.sim.compiled``):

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
  (``qp.box2`` itself, compiled in), the predicted ramp reference's term;
* :func:`reference_rate` is ``ReferenceRate.update`` (``control/prediction.py``):
  the median of the last differences of the reference, for ``--predict``.

Nothing here is designed anew: :func:`pack_controller` reads every number
from a built :class:`~ehb.control.split.MotorValveController` (its settings,
the GPC's precomputed rows ``_PG``, ``_PF2``, ``_pw``, ``_pu``, ``_hv``, the
T tail, the maps' tables). ``tests/test_compiled_loop.py`` runs both on every
maneuver and requires the same commands.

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
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from ehb.control.gpc import GPC
from ehb.control.pid import PID, MotorPID, ValvePI
from ehb.control.qp import box2
from ehb.control.split import MotorValveController
from ehb.control.supervisor import HOLD, MOTOR, VALVE
from ehb.jit import jitable, pmax, pmin
from ehb.maps import InputMap

#: whether the running interpreter's ``sum`` of floats is compensated (3.12+)
COMPENSATED_SUM = sys.version_info >= (3, 12)



class Ch(IntEnum):
    """Slots of a channel's parameter vector ``cf``."""

    KIND = 0      # 0: PID, 1: GPC
    LOG = 1       # 1: the law works on ln(max(y, FLOOR))
    FLOOR = 2     # MPa
    KP = 3
    KI = 4
    KD = 5
    DT = 6
    ALPHA = 7     # derivative filter pole
    SIGN = 8      # -1: reverse acting (the valve PI)
    GAIN = 9      # GPC model's static gain (hold start)
    HOLD = 10     # 1: hold start
    NU = 11
    NA1 = 12      # length of yp
    NB = 13       # length of dup
    PW0 = 14
    PW1 = 15
    PU0 = 16
    PU1 = 17
    H00 = 18
    H01 = 19
    H11 = 20
    NT = 21       # length of tt
    PT0 = 22      # GPC: the predicted ramp's gradient row per unit rate (GPC._pt)
    PT1 = 23


N_CH = len(Ch)
PID_KIND, GPC_KIND = 0, 1


class St(IntEnum):
    """Slots of a channel's state vector ``cs``."""

    STARTED = 0   # PID: a last measurement exists; GPC: the past is filled
    U_PREV = 1    # GPC: u(k-1); PID: the last measurement
    INTEGRAL = 2  # PID
    DERIV = 3     # PID: filtered derivative
    RATE = 4      # GPC: the reference's rate (GPC.reference_rate), set by the split


N_ST = len(St)


class Sp(IntEnum):
    """Slots of the split's parameter vector ``sf`` and state vector ``ss``."""

    KM = 0
    KV = 1
    FLOOR = 2
    LATCH_M = 3
    LATCH_V = 4
    CONFIRM = 5
    VALVE_EVERY = 6
    V_IDLE = 7
    PRED = 8          # 1: the reference is predicted (ReferenceRate)
    DT = 9            # the rate's sample time (the motor period), s
    WINDOW = 10
    LEAD = 11
    MAX_RATE = 12
    # state (``ss``)
    K = 0
    UV = 1
    MODE = 2
    ASKS = 3
    ASKED = 4
    R_LAST = 5        # ReferenceRate: the last reference
    R_HAS = 6         # 1: there is a last reference
    R_N = 7           # differences held
    R_RATE = 8        # the rate estimate
    R_DIFFS = 9       # the differences, oldest first (MAX_WINDOW slots)


#: the longest window of ``PredictionSettings``
MAX_WINDOW = 15
#: where the differences start in ``ss`` (a plain int for the compiled twins)
R_DIFFS0 = int(Sp.R_DIFFS)
N_SF = 13
N_SS = Sp.R_DIFFS + 2 * MAX_WINDOW      # the differences, then a scratch copy to sort


@dataclass(frozen=True)
class CompiledController:
    """A ``MotorValveController`` as the arrays of the compiled twins.

    ``*_cf`` channel parameters (``Ch``), ``*_m`` the GPC rows ``[PG | PF2]``
    (``Nu`` rows; empty for a PID), ``*_tt`` T's tail, ``*_ul``/``*_vl`` the
    map's increasing part (``InputMap._ul``, ``_vl``), ``sf`` the split's
    settings (``Sp``); ``name`` and ``dt_s`` as the object's.
    """

    name: str
    dt_s: float
    motor_cf: np.ndarray
    motor_m: np.ndarray
    motor_tt: np.ndarray
    valve_cf: np.ndarray
    valve_m: np.ndarray
    valve_tt: np.ndarray
    motor_ul: np.ndarray
    motor_vl: np.ndarray
    valve_ul: np.ndarray
    valve_vl: np.ndarray
    sf: np.ndarray

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Fresh state arrays ``(ss, motor_cs, motor_h, valve_cs, valve_h)`` (reset)."""
        mh = np.zeros(int(self.motor_cf[Ch.NA1] + self.motor_cf[Ch.NB]))
        vh = np.zeros(int(self.valve_cf[Ch.NA1] + self.valve_cf[Ch.NB]))
        ss = np.zeros(N_SS)
        ss[Sp.ASKED] = HOLD
        ss[Sp.MODE] = HOLD
        return ss, np.zeros(N_ST), mh, np.zeros(N_ST), vh


def _pack_pid(pid: PID, log: bool, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = pid.settings
    cf = np.zeros(N_CH)
    cf[Ch.KIND] = PID_KIND
    cf[Ch.LOG] = 1.0 if log else 0.0
    cf[Ch.FLOOR] = floor
    cf[Ch.KP], cf[Ch.KI], cf[Ch.KD], cf[Ch.DT] = s.kp, s.ki, s.kd, s.dt_s
    cf[Ch.ALPHA] = pid._alpha
    cf[Ch.SIGN] = pid.sign
    return cf, np.zeros((0, 0)), np.zeros(0)


def _pack_gpc(g: GPC) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = g.settings
    if type(g) is not GPC:
        raise ValueError(f"the compiled loop has no twin of {type(g).__name__} (its model "
                         "changes online); run it through ehb.sim.simulate")
    if not g._fast:
        raise ValueError(f"the compiled GPC covers Nu <= 2 without preview (the closed-form "
                         f"QP); got Nu = {s.Nu}, preview = {s.preview}")
    tt = np.array(g._t_tail, dtype=float)
    if tt.size > g._na1 or (g._nb and tt.size > g._nb):
        raise ValueError("the observer polynomial T is longer than the GPC's past")
    cf = np.zeros(N_CH)
    cf[Ch.KIND] = GPC_KIND
    cf[Ch.LOG] = 1.0 if g.output == "log" else 0.0
    cf[Ch.FLOOR] = s.floor_mpa
    cf[Ch.GAIN] = g._gain
    cf[Ch.HOLD] = 1.0 if s.hold_start else 0.0
    cf[Ch.NU] = s.Nu
    cf[Ch.NA1], cf[Ch.NB], cf[Ch.NT] = g._na1, g._nb, tt.size
    cf[Ch.PW0], cf[Ch.PU0], cf[Ch.H00] = g._pw[0], g._pu[0], g._hv[0][0]
    cf[Ch.PT0] = g._pt[0]
    if s.Nu == 2:
        cf[Ch.PW1], cf[Ch.PU1] = g._pw[1], g._pu[1]
        cf[Ch.PT1] = g._pt[1]
        cf[Ch.H01], cf[Ch.H11] = g._hv[0][1], g._hv[1][1]
    m = np.hstack([np.array(g._PG, dtype=float).reshape(s.Nu, g._na1),
                   np.array(g._PF2, dtype=float).reshape(s.Nu, g._nb)])
    return cf, m, tt


def _pack_channel(ch: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if type(ch) is MotorPID:
        return _pack_pid(ch.pid, False, 1.0)
    if type(ch) is ValvePI:
        return _pack_pid(ch.pid, True, ch.floor_mpa)
    if isinstance(ch, GPC):
        return _pack_gpc(ch)
    raise ValueError(f"the compiled loop has no twin of the channel law {type(ch).__name__}")


def _map_tables(m: InputMap) -> tuple[np.ndarray, np.ndarray]:
    return np.array(m._ul, dtype=float), np.array(m._vl, dtype=float)


def pack_controller(controller: object) -> CompiledController:
    """The arrays of the compiled twin of ``controller``, read from the object.

    Raises
    ------
    ValueError
        When ``controller`` is not a :class:`MotorValveController` of PID/PI
        or GPC channels on the closed-form path (``Nu <= 2``, no preview); the
        message says what to run instead.
    """
    if type(controller) is not MotorValveController:
        raise ValueError(f"the compiled loop runs MotorValveController only, not "
                         f"{type(controller).__name__}; run it through ehb.sim.simulate")
    mcf, mm, mtt = _pack_channel(controller.motor)
    vcf, vm, vtt = _pack_channel(controller.valve)
    sup = controller.supervisor
    sf = np.zeros(N_SF)
    sf[Sp.KM], sf[Sp.KV], sf[Sp.FLOOR] = sup.km, sup.kv, sup.floor_mpa
    sf[Sp.LATCH_M] = 1.0 if sup.latch_motor else 0.0
    sf[Sp.LATCH_V] = 1.0 if sup.latch_valve else 0.0
    sf[Sp.CONFIRM] = sup.confirm
    sf[Sp.VALVE_EVERY] = controller.valve_every
    sf[Sp.V_IDLE] = controller._v_idle
    pred = controller.prediction
    if pred is not None:
        if pred.window > MAX_WINDOW:  # pragma: no cover - PredictionSettings checks it
            raise ValueError(f"the compiled loop holds up to {MAX_WINDOW} differences")
        sf[Sp.PRED], sf[Sp.DT] = 1.0, controller.dt_s
        sf[Sp.WINDOW], sf[Sp.LEAD], sf[Sp.MAX_RATE] = (pred.window, pred.lead_s,
                                                        pred.max_rate_mpa_s)
    mul, mvl = _map_tables(controller.motor_map)
    vul, vvl = _map_tables(controller.valve_map)
    return CompiledController(controller.name, controller.dt_s, mcf, mm, mtt, vcf, vm, vtt,
                              mul, mvl, vul, vvl, sf)


# -- the twins ------------------------------------------------------------------------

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
    # fv = D'M (G y_f + F2 Du_f - W) - D'H[:, 0] u_prev   (eq 37, level coordinates)
    r = _transform(cf, pressure_ref_mpa)
    fv0 = (py_sum_dot(m, 0, 0, h, 0, na1) + py_sum_dot(m, 0, na1, h, na1, nb)
           - r * cf[Ch.PW0] - up * cf[Ch.PU0])
    # a predicted ramp reference (GPC._rate): d ln r/dt = rate/r on the log channel
    rate = 0.0
    if cs[St.RATE] != 0.0:
        rate = cs[St.RATE]
        if cf[Ch.LOG] != 0.0:
            rate = rate / pmax(pressure_ref_mpa, cf[Ch.FLOOR])
    if rate != 0.0:
        fv0 -= rate * cf[Ch.PT0]
    if cf[Ch.NU] == 1.0:
        u = pmin(pmax(-fv0 / cf[Ch.H00], 0.0), 1.0)
    else:
        fv1 = (py_sum_dot(m, 1, 0, h, 0, na1) + py_sum_dot(m, 1, na1, h, na1, nb)
               - r * cf[Ch.PW1] - up * cf[Ch.PU1])
        if rate != 0.0:
            fv1 -= rate * cf[Ch.PT1]
        u = box2(cf[Ch.H00], cf[Ch.H01], cf[Ch.H11], fv0, fv1)[0]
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
    ref_dz = pressure_ref_mpa
    if sf[Sp.PRED] != 0.0:
        # ReferenceRate.update and .lead; the rate goes to both channels (GPC.reference_rate)
        rate = reference_rate(sf, ss, pressure_ref_mpa)
        ref_dz = pmax(pressure_ref_mpa + rate * sf[Sp.LEAD], 0.0)
        mcs[St.RATE] = rate
        vcs[St.RATE] = rate
    prev = int(ss[Sp.MODE])
    mode = dead_zone_mode(sf, ref_dz, pressure_mpa, prev)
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
