"""The motor/valve controller as flat arrays for its compiled twins (STYLE habit 14).

:func:`pack_controller` reads every number from a built
:class:`~ehb.control.split.MotorValveController` (its settings, the GPC's
precomputed rows ``_PG``, ``_PF2``, ``_pw``, ``_pu``, ``_hv`` and the tracking
mode's (``_track``), the T tail, the
maps' tables, the prediction's settings) into a :class:`CompiledController`;
the slot enums ``Ch``, ``St``, ``Sp`` name where each number sits. Nothing is
designed anew here. The twins that run on these arrays are in
``ehb.control.twins``; ``tests/test_compiled_loop.py`` runs both on every
maneuver and requires the same commands.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ehb.control.gpc import GPC
from ehb.control.pid import PID, MotorPID, ValvePI
from ehb.control.split import MotorValveController
from ehb.control.supervisor import HOLD
from ehb.maps import InputMap, output_params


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
    WA = 24       # GPC: the output map's a (0: none, z = y; ehb.maps.OutputMap)
    WPSI = 25     # GPC: the output map's psi, MPa
    TRACK = 26    # GPC: the tracking mode's rate threshold, MPa/s (0: no tracking mode)
    TPW0 = 27     # GPC tracking mode: its rows as PW0 .. PT1 (GPC._track)
    TPW1 = 28
    TPU0 = 29
    TPU1 = 30
    TH00 = 31
    TH01 = 32
    TH11 = 33
    TPT0 = 34
    TPT1 = 35


N_CH = len(Ch)
PID_KIND, GPC_KIND = 0, 1


class St(IntEnum):
    """Slots of a channel's state vector ``cs``."""

    STARTED = 0   # PID: a last measurement exists; GPC: the past is filled
    U_PREV = 1    # GPC: u(k-1); PID: the last measurement
    INTEGRAL = 2  # PID
    DERIV = 3     # PID: filtered derivative
    RATE = 4      # GPC: the reference's rate (GPC.reference_rate), set by the split
    TRACKING = 5  # GPC: 1 while the tracking mode plans (GPC.tracking)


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
    ZERO = 13         # the sensor's zero, subtracted from every reading (MPa)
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
N_SF = 14
N_SS = Sp.R_DIFFS + 2 * MAX_WINDOW      # the differences, then a scratch copy to sort


@dataclass(frozen=True)
class CompiledController:
    """A ``MotorValveController`` as the arrays of the compiled twins.

    ``*_cf`` channel parameters (``Ch``), ``*_m`` the GPC rows ``[PG | PF2]``
    (``Nu`` rows, then the tracking mode's two if it has one; empty for a
    PID), ``*_tt`` T's tail, ``*_ul``/``*_vl`` the map's increasing part
    (``InputMap._ul``, ``_vl``), ``sf`` the split's settings (``Sp``); ``name``
    and ``dt_s`` as the object's.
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
    cf[Ch.WA], cf[Ch.WPSI] = output_params(g.output_map)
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
    rows = [(g._PG, g._PF2, s.Nu)]
    tr = g._track
    if tr is not None:
        cf[Ch.TRACK] = s.track_rate_mpa_s
        cf[Ch.TPW0], cf[Ch.TPW1] = tr.pw
        cf[Ch.TPU0], cf[Ch.TPU1] = tr.pu
        cf[Ch.TH00], cf[Ch.TH01], cf[Ch.TH11] = tr.hv[0][0], tr.hv[0][1], tr.hv[1][1]
        cf[Ch.TPT0], cf[Ch.TPT1] = tr.pt
        rows.append((tr.PG, tr.PF2, 2))
    m = np.vstack([np.hstack([np.array(pg, dtype=float).reshape(n, g._na1),
                              np.array(pf, dtype=float).reshape(n, g._nb)])
                   for pg, pf, n in rows])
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
    if controller.coast_stop is not None:
        raise ValueError("the coast stop (ehb.control.coast) has no compiled twin; run the "
                         "controller through ehb.sim.simulate")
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
    sf[Sp.ZERO] = controller.sensor_zero_mpa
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
