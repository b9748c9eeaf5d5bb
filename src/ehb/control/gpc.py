"""Generalized predictive control for a CARIMA model, with input constraints (eqs 25-37).

Symbols (docs/model.md §14): ``A``, ``B`` the ARX polynomials, ``d`` the delay,
``Atilde = A*Delta``, ``E_j``, ``G_j`` the Diophantine solutions, ``F1`` the
Np x Nu step-response matrix, ``F2`` and ``G`` the free-response matrices,
``Np``, ``Nu`` the horizons, ``Gamma = gamma*I`` the control weights, ``DU`` the
future input increments, ``W`` the reference over the horizon.

CARIMA model, with ``B_full = z^-(1+d) B`` (our ARX convention, eq 17):

    A(z^-1) y(k) = B_full(z^-1) u(k) + xi(k)                             (eq 25)
    Atilde(z^-1) y(k) = B_full(z^-1) Du(k) + xi(k)                       (eq 26)
    y(k+j) = G_j y(k) + H_j Du(k+j)         (split into future and past Du; eq 27)
    1 = Atilde E_j + z^-j G_j,   H_j = E_j B_full                        (eq 28)
    J = (Y - W)'(Y - W) + DU' Gamma DU                                    (eq 32)
    Y = F1 DU + F2 DU_past + G Y_past                                     (eq 33)
    0 <= u(k+i) <= 1  <=>  C DU <= L,  C = [-C0; C0]                      (eqs 35-36)

The QP ``min 1/2 DU'H DU + f'DU`` has ``H = 2(F1'F1 + Gamma)`` and
``f = 2 F1'(Y_free - W)`` (eq 37). In level coordinates ``v_i = u(k+i)`` the
constraints are a box; ``step`` solves that box form in closed form for
``Nu <= 2`` from precomputed matrices, ``qp`` gives the QP as data.

Delay handling (docs/model.md §14): the controller uses the model's delay and
predicts from ``N1 = d + 1``, the first sample the present input can move.

Output map (docs/model.md §26): with an ``ehb.maps.OutputMap`` ``g`` the
pressurising model is in ``z = g(y)``; the channel takes the measurement and
the reference through ``g`` (and a reference's rate through ``g'``), so the
law works where the model is linear. Without it ``z = y``.

Tracking mode (ours, docs/model.md §25; off by default): with
``track_ramp_steps = n > 0``, once the reference's rate (``reference_rate``,
from ``ehb.control.prediction``) exceeds ``track_rate_mpa_s`` in size and
until it falls below ``TRACK_LEAVE`` of it, the channel plans two input
levels, ``u(k)`` and ``u(k + n)``, with the input on a straight line between
them and held after (``n = 1`` is the classic ``Nu = 2``): ``DU = D_n v - c``
over the first ``n + 1`` moves, ``D_n`` the interpolation's increments. The
same past and model, other gain rows: a holding reference (a step, a hold)
keeps the designed settings, a moving one gets a plan that can rise with it.
``Gamma = gamma I`` weighs each of the ``n + 1`` increments, so the line's
slope is weighed ``gamma (v1 - v0)^2 / n``: less than a second level of
``Nu = 2`` at the same ``gamma``.

Noise (the motor PWM must not chatter on sensor noise): the observer polynomial
``T = (1 - observer_pole z^-1)^observer_order`` filters the past in the
predictor (``y_f = y/T``, ``Du_f = Du/T``), so noise moves the input less; the
response to the reference is unchanged.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, replace
from operator import mul

import numpy as np

from ehb.control.carima import Predictor, diophantine, predictor
from ehb.control.qp import QP, box2, solve_active_set, solve_box
from ehb.lti import ARXModel
from ehb.maps import OutputMap

# the CARIMA predictor moved to ehb.control.carima; importable from here as before
__all__ = ["GPC", "GPCSettings", "NP_MAX", "NP_MIN", "NU_MAX", "NU_MIN", "Predictor",
           "TRACK_LEAVE", "diophantine", "predictor"]

#: the horizons' limits, checked by ``GPCSettings`` and by the CLI's ``--np``/``--nu``
NP_MIN, NP_MAX = 1, 200
NU_MIN, NU_MAX = 1, 5
#: the tracking mode starts when ``|rate|`` exceeds ``track_rate_mpa_s`` and ends when it
#: falls below this fraction of it: a rate near the threshold does not flick the law
TRACK_LEAVE = 0.5


@dataclass(frozen=True)
class GPCSettings:
    """Horizons, weights and options of one GPC channel.

    The defaults are a generic channel with the paper's horizons (Np = 8,
    Nu = 2, Figure 20); ehb's controllers use ``ehb.sim.controllers.MOTOR_GPC``
    and ``VALVE_GPC``, which the CLI's help reads.

    Parameters
    ----------
    Np : int
        Prediction horizon (number of predicted samples), ``NP_MIN..NP_MAX``.
    Nu : int
        Control horizon, ``NU_MIN..NU_MAX``, not more than ``Np``.
    gamma : float
        Control weight: ``Gamma = gamma * I``.
    preview : bool
        Use the known future reference over the horizon (else it is held).
    floor_mpa : float
        For log-pressure channels: pressures below it are taken as it.
    observer_pole, observer_order : float, int
        The CARIMA observer polynomial ``T = (1 - pole z^-1)^order`` (pole 0:
        ``T = 1``). It filters the past in the predictor, so sensor noise moves
        the input less; the response to the reference is unchanged.
    hold_start : bool
        On (re)start at pressure ``y`` take the past input as ``y/K`` (K the
        model's static gain) instead of 0: the pump holds ``y`` behind its check
        valves as the model would with that input, and the motor needs more than
        it to turn against the pressure (the motor channel).
    track_ramp_steps : int
        The tracking mode (module notes): while ``|reference_rate|`` exceeds
        ``track_rate_mpa_s``, two levels ``u(k)`` and ``u(k + n)`` on a straight
        line instead of ``Nu`` held ones; ``n = 1`` is ``Nu = 2``. 0: off.
        Needs ``Nu <= 2``, no preview and ``n < Np``.
    track_rate_mpa_s : float
        The reference's rate (MPa/s, > 0) above which the tracking mode plans.
    """

    Np: int = 8
    Nu: int = 2
    gamma: float = 0.01
    preview: bool = False
    floor_mpa: float = 0.05
    observer_pole: float = 0.0
    observer_order: int = 2
    hold_start: bool = False
    track_ramp_steps: int = 0
    track_rate_mpa_s: float = 1.0

    def __post_init__(self) -> None:
        if int(self.Np) != self.Np or not NP_MIN <= self.Np <= NP_MAX:
            raise ValueError(f"Np must be a whole number in {NP_MIN}..{NP_MAX}, got {self.Np!r}")
        if int(self.Nu) != self.Nu or not NU_MIN <= self.Nu <= NU_MAX:
            raise ValueError(f"Nu must be a whole number in {NU_MIN}..{NU_MAX}, got {self.Nu!r}")
        if self.Nu > self.Np:
            raise ValueError(f"Nu ({self.Nu}) must not exceed Np ({self.Np})")
        if not (math.isfinite(self.gamma) and self.gamma >= 0.0):
            raise ValueError(f"gamma must be a finite number >= 0, got {self.gamma!r}")
        if not self.floor_mpa > 0.0:
            raise ValueError(f"floor_mpa must be > 0, got {self.floor_mpa!r}")
        if not 0.0 <= self.observer_pole < 1.0:
            raise ValueError(f"observer_pole must lie in [0, 1), got {self.observer_pole!r}")
        if int(self.observer_order) != self.observer_order or not 1 <= self.observer_order <= 4:
            raise ValueError(f"observer_order must be 1..4, got {self.observer_order!r}")
        n = self.track_ramp_steps
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 0 <= n < self.Np:
            raise ValueError(f"track_ramp_steps must be a whole number in 0..Np-1 "
                             f"(0..{self.Np - 1} with Np = {self.Np}), got {n!r}: the tracking "
                             f"mode's second level lies inside the horizon (0 turns the mode "
                             f"off; ehb simulate --track N)")
        if n and (self.Nu > 2 or self.preview):
            raise ValueError("the tracking mode (track_ramp_steps > 0) needs Nu <= 2 and no "
                             "preview: it plans from the reference's rate, in closed form "
                             "(track_ramp_steps = 0 turns it off; ehb simulate --track 0)")
        if not (math.isfinite(self.track_rate_mpa_s) and self.track_rate_mpa_s > 0.0):
            raise ValueError(f"track_rate_mpa_s must be a finite number > 0 MPa/s, "
                             f"got {self.track_rate_mpa_s!r}")

    def T(self) -> np.ndarray:
        """The observer polynomial ``T = (1 - observer_pole z^-1)^observer_order``."""
        t = np.array([1.0])
        for _ in range(self.observer_order if self.observer_pole > 0 else 0):
            t = np.convolve(t, [1.0, -self.observer_pole])
        return t


def _gain_rows(F1: np.ndarray, F2: np.ndarray, G: np.ndarray, D: np.ndarray,
               H: np.ndarray) -> tuple[list[list[float]], list[list[float]], np.ndarray,
                                       list[float], list[float], list[list[float]]]:
    """The closed-form law's precomputed rows for ``DU = D v - c`` (levels ``v``).

    ``fv = D'M (G y_f + F2 Du_f - W) - D'H[:, 0] u_prev``, ``M = 2 F1'``: returns
    ``D'M G``, ``D'M F2``, ``D'M``, its row sums, ``D'H[:, 0]`` and ``D'H D``.
    """
    M = 2.0 * F1.T
    PW = D.T @ M
    return ((PW @ G).tolist(), (PW @ F2).tolist(), PW, PW.sum(axis=1).tolist(),
            (D.T @ H[:, 0]).tolist(), (D.T @ H @ D).tolist())


class _TrackGains:
    """The tracking mode's rows (``_gain_rows``) and its ramp term ``pt``."""

    def __init__(self, PG: list[list[float]], PF2: list[list[float]], PW: np.ndarray,
                 pw: list[float], pu: list[float], hv: list[list[float]]) -> None:
        self.PG, self.PF2, self.PW, self.pw, self.pu, self.hv = PG, PF2, PW, pw, pu, hv
        self.pt: list[float] = [0.0, 0.0]


class GPC:
    """One GPC channel: reference and measurement in, linearised input ``u`` out.

    Parameters
    ----------
    model : ARXModel
        The plant model (pressure in MPa, or ``ln`` pressure for ``output="log"``).
    settings : GPCSettings
        Horizons, weights, options.
    output : str
        ``"linear"`` (pressurising, eq 17) or ``"log"`` (depressurising, eq 18).
    preview : callable, optional
        ``preview(t_array) -> reference`` for ``settings.preview``; ``step`` gets
        the time ``t_s`` of the current sample to look it up.
    output_map : OutputMap, optional
        For ``output="linear"``: the model is in ``z = g(y)`` (module notes).

    Examples
    --------
    >>> from ehb.ident import PAPER_EQ17
    >>> gpc = GPC(PAPER_EQ17, GPCSettings(Np=8, Nu=2))
    >>> 0.0 <= gpc.step(0.0, 8.0, 0.0) <= 1.0
    True
    """

    def __init__(self, model: ARXModel, settings: GPCSettings | None = None,
                 output: str = "linear",
                 preview: Callable[[np.ndarray], np.ndarray] | None = None,
                 output_map: OutputMap | None = None) -> None:
        if output not in ("linear", "log"):
            raise ValueError(f"output must be 'linear' or 'log', got {output!r}")
        if output_map is not None and output != "linear":
            raise ValueError("an output map applies to the linear (pressurising) channel; "
                             "the log channel's map is ln y")
        self.settings = settings if settings is not None else GPCSettings()
        self.output = output
        #: the Wiener output map (None: the model is in the pressure itself)
        self.output_map = None if output_map is None or output_map.identity else output_map
        self.dt_s = model.ts_s
        self._preview = preview
        if self.settings.preview and preview is None:
            raise ValueError("settings.preview needs a preview(t) function of the reference")
        self.set_model(model)
        self.reset()

    # -- model and precomputation ----------------------------------------------
    def set_model(self, model: ARXModel) -> None:
        """Use ``model`` from the next step on (self-tuning calls this)."""
        s = self.settings
        self.model = model
        sg = model.static_gain() if abs(float(np.sum(model.A()))) > 1e-12 else 0.0
        self._gain = sg if math.isfinite(sg) else 0.0
        N1 = model.delay_samples + 1
        n = s.track_ramp_steps
        # one predictor for both plans: the first Nu columns of F1 are the designed law's,
        # the first n + 1 the tracking mode's (F2 and G do not depend on the moves)
        full = predictor(model, s.Np, max(s.Nu, n + 1), N1, s.T())
        self.pred = (full if full.F1.shape[1] == s.Nu
                     else replace(full, F1=np.ascontiguousarray(full.F1[:, :s.Nu])))
        self._t_tail = self.pred.T[1:].tolist()
        F1, F2, G = self.pred.F1, self.pred.F2, self.pred.G
        self.H = 2.0 * (F1.T @ F1 + s.gamma * np.eye(s.Nu))  # eq 37
        # level coordinates: DU = D v - c,  c = [u_prev, 0, ...]
        D = np.eye(s.Nu) - np.eye(s.Nu, k=-1)
        self._D = D
        self.Hv = D.T @ self.H @ D
        self._PG, self._PF2, self._PW, self._pw, self._pu, self._hv = _gain_rows(
            F1, F2, G, D, self.H)
        self._track: _TrackGains | None = None
        if n:
            # two levels u(k), u(k+n) on a straight line: DU over the first n + 1 moves
            F1t = np.ascontiguousarray(full.F1[:, :n + 1])
            Dt = np.zeros((n + 1, 2))
            Dt[0, 0] = 1.0
            Dt[1:, 0], Dt[1:, 1] = -1.0 / n, 1.0 / n
            Ht = 2.0 * (F1t.T @ F1t + s.gamma * np.eye(n + 1))
            self._track = _TrackGains(*_gain_rows(F1t, F2, G, Dt, Ht))
        self._N1 = N1
        self.set_rate_horizon(getattr(self, "rate_horizon_s", math.inf))
        self._na1 = G.shape[1]
        self._nb = F2.shape[1]
        self._fast = s.Nu <= 2 and not s.preview

    def set_rate_horizon(self, horizon_s: float) -> None:
        """Predict a moving reference as a ramp up to ``horizon_s`` ahead, held after.

        With ``reference_rate`` set, the reference over the horizon is
        ``W_j = r + rate * min(tau_j, horizon_s)``, ``tau_j = (N1 + j) Ts``
        (``ehb.control.prediction``).
        """
        if not horizon_s >= 0.0:
            raise ValueError(f"horizon_s must be >= 0, got {horizon_s!r}")
        self.rate_horizon_s = horizon_s
        self._tau = np.minimum((self._N1 + np.arange(self.settings.Np)) * self.model.ts_s,
                               horizon_s)
        # the ramp's part of the gradient, per unit rate
        self._pt = (self._PW @ self._tau).tolist()
        if self._track is not None:
            self._track.pt = (self._track.PW @ self._tau).tolist()

    def reset(self) -> None:
        """Forget the past: the next step starts from rest at its measurement."""
        self._yp: list[float] = []
        self._dup = [0.0] * self._nb
        self.u_prev = 0.0
        self._t = 0.0
        #: the reference's rate (MPa/s) the next step predicts it with over the horizon
        #: (``MotorValveController`` with a predictor sets it; 0: held constant)
        self.reference_rate = 0.0
        #: whether the last step planned in the tracking mode
        self.tracking = False

    # -- one step ------------------------------------------------------------------
    def _transform(self, pressure_mpa: float) -> float:
        if self.output == "log":
            return math.log(max(pressure_mpa, self.settings.floor_mpa))
        if self.output_map is not None:
            return self.output_map.scalar(pressure_mpa)
        return pressure_mpa

    def _observe(self, pressure_mpa: float) -> None:
        yt = self._transform(pressure_mpa)
        tt = self._t_tail
        if not self._yp:
            # at rest: a flat past, filtered by T: y_f = y / T(1)
            self._yp = [yt / (1.0 + sum(tt))] * self._na1
            if self.settings.hold_start and self._gain > 0.0:
                # the pump behind closed check valves holds y as the model would
                # with the input y/K: start from that input, not from zero
                self.u_prev = min(max(yt / self._gain, 0.0), 1.0)
            return
        # y_f(k) = y(k) - t1 y_f(k-1) - t2 y_f(k-2) ...   (y_f = y/T)
        for i, ti in enumerate(tt):
            yt -= ti * self._yp[i]
        self._yp.insert(0, yt)
        self._yp.pop()

    def _rate(self, pressure_ref_mpa: float) -> float:
        """The reference's rate in the channel's output (for ``log``: d ln r/dt = rate/r)."""
        if self.output == "log":
            return self.reference_rate / max(pressure_ref_mpa, self.settings.floor_mpa)
        if self.output_map is not None:                 # dz/dt = g'(r) dr/dt
            return self.reference_rate * self.output_map.slope_scalar(pressure_ref_mpa)
        return self.reference_rate

    def _reference(self, pressure_ref_mpa: float) -> np.ndarray | float:
        s = self.settings
        if not s.preview:
            if self.reference_rate != 0.0:        # predicted as a ramp over the horizon
                return (self._transform(pressure_ref_mpa)
                        + self._rate(pressure_ref_mpa) * self._tau)
            return self._transform(pressure_ref_mpa)
        t = self._t + (self.pred.N1 + np.arange(s.Np)) * self.dt_s
        if self._preview is None:  # pragma: no cover - checked in __init__
            raise ValueError("no reference preview function")
        r = np.asarray(self._preview(t), dtype=float)
        if self.output == "log":
            return np.log(np.maximum(r, s.floor_mpa))
        if self.output_map is not None:
            return self.output_map(r)
        return r

    def free_response(self) -> np.ndarray:
        """``Y_free = F2 DU_past + G Y_past`` for the current past."""
        return self.pred.F2 @ np.array(self._dup) + self.pred.G @ np.array(self._yp)

    def qp(self, pressure_ref_mpa: float) -> QP:
        """The current step's QP in DU as data (after ``_observe``): the designed law's
        (the tracking mode's two levels are solved in closed form in ``step``)."""
        s = self.settings
        W = self._reference(pressure_ref_mpa)
        f = 2.0 * self.pred.F1.T @ (self.free_response() - W)
        C0 = np.tril(np.ones((s.Nu, s.Nu)))
        A = np.vstack([-C0, C0])
        b = np.concatenate([np.full(s.Nu, self.u_prev), np.full(s.Nu, 1.0 - self.u_prev)])
        return QP(self.H, f, A, b)

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float) -> float:
        """One control period at time ``t_s``; returns ``u(k)`` in [0, 1]."""
        self._t = t_s
        self._observe(pressure_mpa)
        s = self.settings
        up = self.u_prev
        if self._fast:
            # fv = D'M (G y_f + F2 Du_f - W) - D'H[:, 0] u_prev, from precomputed rows
            r = self._transform(pressure_ref_mpa)
            yp, dup = self._yp, self._dup
            PG, PF2, pw, pu, h, pt = self._PG, self._PF2, self._pw, self._pu, self._hv, self._pt
            tr = self._track
            if tr is not None:
                # in above the threshold, out below TRACK_LEAVE of it (no flicker near it)
                rate_abs = abs(self.reference_rate)
                self.tracking = rate_abs > s.track_rate_mpa_s * (
                    TRACK_LEAVE if self.tracking else 1.0)
                if self.tracking:
                    PG, PF2, pw, pu, h, pt = tr.PG, tr.PF2, tr.pw, tr.pu, tr.hv, tr.pt
            g0, f0 = PG[0], PF2[0]
            fv0 = (sum(map(mul, g0, yp)) + sum(map(mul, f0, dup))
                   - r * pw[0] - up * pu[0])
            rate = self._rate(pressure_ref_mpa) if self.reference_rate != 0.0 else 0.0
            if rate:
                fv0 -= rate * pt[0]
            if len(h) == 1:
                u = min(max(-fv0 / h[0][0], 0.0), 1.0)
            else:
                g1, f1 = PG[1], PF2[1]
                fv1 = (sum(map(mul, g1, yp)) + sum(map(mul, f1, dup))
                       - r * pw[1] - up * pu[1])
                if rate:
                    fv1 -= rate * pt[1]
                u = box2(h[0][0], h[0][1], h[1][1], fv0, fv1)[0]
        else:
            qp = self.qp(pressure_ref_mpa)
            if s.Nu <= 2:
                fv = self._D.T @ (qp.f - self.H[:, 0] * up)
                u = float(solve_box(self.Hv, fv)[0])
            else:
                u = up + float(solve_active_set(qp).x[0])
            u = min(max(u, 0.0), 1.0)
        if self._nb:
            # Du_f(k) = Du(k) - t1 Du_f(k-1) - ...   (Du_f = Du/T)
            duf = u - up
            for i, ti in enumerate(self._t_tail):
                duf -= ti * self._dup[i]
            self._dup.insert(0, duf)
            self._dup.pop()
        self.u_prev = u
        return u
