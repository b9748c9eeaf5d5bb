"""Physical-model predictive control: the plant's own equations as the predictor.

Not in the paper. The paper's GPC predicts with a linear ARX model of each
stage; the pump it models can lower the pressure, its motor starts without
breakaway and its delay is a whole number of 10 ms steps. The plant cannot do
the first and does not do the others, and on the family of plants that is most
of what the linear pair leaves on a moving reference (docs/model.md §25, §30).
This controller predicts with the plant's physical equations instead (eqs
1-8, ``ehb.plant``), their parameters fitted to the unit's bench record
(``ehb.ident.physical``):

* **Model.** A copy of the plant, ``ehb.plant.Plant(params)`` on the fitted
  parameters, runs beside the real one on the commands the controller sends
  (a parallel model: its motor speed, hose pressure and delay lines are the
  states the sensor does not show).
* **Observer.** The reading ``y_m`` is compared with the model's pressure as
  the sensor would show it, ``clip(y + zero + d, 0)``; the difference moves
  the output disturbance ``d`` by ``observer_gain`` of itself each step (the
  disturbance model of DMC; Cutler and Ramaker 1980). It is the integral
  action: a model that is off by a steady amount is corrected by ``d``.
* **Reference.** The reference is predicted over the horizon from its own
  past (no preview, :func:`predict_reference`): a least-squares parabola or
  line through the last ``window`` samples since the last jump where one
  describes them, the newest line after a corner of a straight reference,
  else a cautious ramp from two secants (a pedal's noisy,
  quantised reference). A reference that comes with the pedal's input (the
  pedal chain's) gets no parabola or corner: its quantisation steps would
  read as curvature. A step is a jump, so after a step the prediction holds
  the new value.
* **Choice.** Each step every candidate command of a small grid (motor PWM
  with the valve shut, valve PWM with the motor off, both off) is held over
  ``horizon_s`` on a copy of the model; its cost is the summed squared error
  of ``y + d`` against the predicted reference, plus ``start_cost`` if it
  starts the motor and ``open_cost`` if it opens the valve. The cheapest is
  sent. The valve is re-chosen on its 20 ms carrier only (the split's rate).
* **Coast check.** A motor level is sent only where running it for one
  period and then stopping keeps the pressure, over the horizon and a tail
  of ``tail_s`` after it, at or below the highest predicted reference: what
  is in the line when the motor stops still arrives (the time-optimal
  switching rule, "stop where the coast reaches the target"). The horizon
  alone ends before the coast does.

The candidates run through the plant kernel in one compiled call per step
(numba): 29 candidates over about 0.1 s take about 0.3 ms on one core.

Symbols: ``y`` wheel pressure (MPa), ``r`` reference (MPa), ``d`` output
disturbance (MPa), ``zero`` the sensor's zero error the fit found (MPa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ehb.control.base import PedalInput, PwmCommand, is_number
from ehb.jit import USE_NUMBA, jitable
from ehb.params import PlantParams
from ehb.plant import Plant, PlantTrace
from ehb.plant.embed import OUTPUT_Y, kernel, kernel_arrays

_advance = kernel()
#: a first reading this far above the zero starts the model under pressure (MPa)
START_MPA = 0.5


@dataclass(frozen=True)
class PmpcSettings:
    """The physical-model predictive controller's settings.

    Parameters
    ----------
    dt_s : float
        Control period (s); the motor is re-chosen every period.
    valve_every : int or None
        The valve is re-chosen every ``valve_every`` periods, on its carrier's
        start; ``None``: one carrier period (2 at 10 ms with the 50 Hz carrier).
    horizon_s : float or None
        How long each candidate is held on the model (s). ``None``: the model's
        delay (tube and pad gap) plus ``horizon_extra_s``. It must cover the
        delay and the motor's spin-up, else no candidate shows its effect.
    horizon_extra_s : float
        The horizon past the model's delay when ``horizon_s`` is ``None`` (s).
    tail_s : float
        The coast check's look past the horizon (s): a motor level is a
        candidate only where running it for one period and then stopping
        keeps the model's pressure, up to this long after the horizon, at or
        below the highest predicted reference (what is in the line when the
        motor stops still arrives). Both off is run over the horizon and the
        tail too; the latch is judged at the tail's end. No cost counts the
        tail. It rounds to whole plant ticks; 0: no coast check (the latch
        at the horizon's end).
    coast_margin_mpa : float
        Added to the highest predicted reference in the coast check where the
        prediction is held (within ``floor_mpa``; elsewhere no margin): below
        0, a held reference is approached that far short, the margin for a
        fitted model whose coast falls short of the unit's (-0.05 MPa,
        ``floor_mpa`` below: the edge of eq 40's band at low pressure).
    motor_levels, valve_levels : tuple of float
        The candidate duties (each in (0, 1]); "both off" is always a candidate.
    start_cost, open_cost : float
        Added to a candidate's cost (MPa^2 s) when it starts the motor or opens
        the valve: the price of an actuator start, against chatter.
    observer_gain : float
        Share of the reading's difference from the model taken into ``d`` per
        step, in (0, 1].
    window : int
        References the parabola is fitted to (at least 3).
    jump_mpa : float
        A difference between two references larger than this past the
        median difference is a jump (a step): the fit starts after it.
    curvature_gate : float
        The parabola's curvature is kept only where it leaves at most this
        share of a straight line's squared residual (:func:`predict_reference`).
    fit_tol_mpa : float
        RMS residual up to which a fitted parabola or line is taken to
        describe the reference (MPa); a rougher one is noise or quantisation.
    rate_window : int
        Samples whose secant gives the rate of a reference no fit describes.
    band, floor_mpa : float
        Eq 40's dead zone on the prediction: where both actuators off would
        keep the predicted pressure within ``max(band * r, floor_mpa)`` of the
        predicted reference over the whole horizon, both stay off.
    band_above : float or None
        The band's share above the reference (``None``: ``band``): a pressure
        over the reference is what the driver feels as the car braking harder
        than asked, and the valve that takes it off is not a motor start.
    latch_mpa : float
        Eq 40's latch: a running motor keeps running (at the cheapest level)
        while holding would leave the pressure at the tail's end (the
        horizon's without a tail) less than this above the reference; an
        open valve likewise, below (MPa; 0 is
        eq 40's latch, which holds until the error reaches zero).
    """

    dt_s: float = 0.01
    valve_every: int | None = None
    horizon_s: float | None = None
    horizon_extra_s: float = 0.05
    tail_s: float = 0.1
    coast_margin_mpa: float = -0.05
    motor_levels: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    valve_levels: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45,
                                       0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0)
    start_cost: float = 0.002
    open_cost: float = 0.002
    observer_gain: float = 0.1
    window: int = 9
    jump_mpa: float = 0.5
    curvature_gate: float = 0.25
    fit_tol_mpa: float = 0.01
    rate_window: int = 20
    band: float = 0.05
    floor_mpa: float = 0.05
    band_above: float | None = 0.02
    latch_mpa: float = 0.05

    def __post_init__(self) -> None:
        if not (is_number(self.dt_s) and 0.0 < self.dt_s <= 0.1):
            raise ValueError(f"dt_s must lie in (0, 0.1] s, got {self.dt_s!r}")
        if self.valve_every is not None and (int(self.valve_every) != self.valve_every
                                             or self.valve_every < 1):
            raise ValueError(f"valve_every must be None or a whole number >= 1, got "
                             f"{self.valve_every!r}")
        if self.horizon_s is not None and not (is_number(self.horizon_s)
                                               and self.dt_s <= self.horizon_s <= 1.0):
            raise ValueError(f"horizon_s must be None or lie in [dt_s, 1] s, got "
                             f"{self.horizon_s!r}")
        if not (is_number(self.horizon_extra_s) and 0.0 <= self.horizon_extra_s <= 0.5):
            raise ValueError(f"horizon_extra_s must lie in [0, 0.5] s, got "
                             f"{self.horizon_extra_s!r}")
        if not (is_number(self.tail_s) and 0.0 <= self.tail_s <= 0.5):
            raise ValueError(f"tail_s must lie in [0, 0.5] s, got {self.tail_s!r}")
        if not (is_number(self.coast_margin_mpa) and -1.0 <= self.coast_margin_mpa <= 1.0):
            raise ValueError(f"coast_margin_mpa must lie in [-1, 1] MPa, got "
                             f"{self.coast_margin_mpa!r}")
        for name in ("motor_levels", "valve_levels"):
            levels = getattr(self, name)
            if not levels or not all(is_number(u) and 0.0 < u <= 1.0 for u in levels):
                raise ValueError(f"{name} must be a non-empty tuple of duties in (0, 1], "
                                 f"got {levels!r}")
        for name in ("start_cost", "open_cost"):
            if not (is_number(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise ValueError(f"{name} must be a finite cost >= 0, got "
                                 f"{getattr(self, name)!r}")
        if not (is_number(self.observer_gain) and 0.0 < self.observer_gain <= 1.0):
            raise ValueError(f"observer_gain must lie in (0, 1], got {self.observer_gain!r}")
        if int(self.window) != self.window or not 3 <= self.window <= 50:
            raise ValueError(f"window must be a whole number in 3..50, got {self.window!r}")
        if not (is_number(self.jump_mpa) and self.jump_mpa > 0.0):
            raise ValueError(f"jump_mpa must be a finite pressure > 0 MPa, got "
                             f"{self.jump_mpa!r}")
        if not (is_number(self.curvature_gate) and 0.0 <= self.curvature_gate <= 1.0):
            raise ValueError(f"curvature_gate must lie in [0, 1], got {self.curvature_gate!r}")
        if not (is_number(self.fit_tol_mpa) and self.fit_tol_mpa >= 0.0):
            raise ValueError(f"fit_tol_mpa must be a finite RMS >= 0 MPa, got "
                             f"{self.fit_tol_mpa!r}")
        if int(self.rate_window) != self.rate_window or not 2 <= self.rate_window <= 200:
            raise ValueError(f"rate_window must be a whole number in 2..200, got "
                             f"{self.rate_window!r}")
        if self.window > self.rate_window:
            raise ValueError(f"window ({self.window!r}) must not exceed rate_window "
                             f"({self.rate_window!r}): the fit's samples are the newest of "
                             "those kept")
        if not (is_number(self.band) and 0.0 <= self.band <= 0.5):
            raise ValueError(f"band must lie in [0, 0.5] (eq 40's k), got {self.band!r}")
        if self.band_above is not None and not (is_number(self.band_above)
                                                and 0.0 <= self.band_above <= 0.5):
            raise ValueError(f"band_above must be None or lie in [0, 0.5], got "
                             f"{self.band_above!r}")
        if not (is_number(self.latch_mpa) and 0.0 <= self.latch_mpa <= 1.0):
            raise ValueError(f"latch_mpa must lie in [0, 1] MPa, got {self.latch_mpa!r}")
        if not (is_number(self.floor_mpa) and self.floor_mpa >= 0.0):
            raise ValueError(f"floor_mpa must be a finite pressure >= 0 MPa, got "
                             f"{self.floor_mpa!r}")


def predict_reference(past: np.ndarray, dt_s: float, tau_s: np.ndarray,
                      settings: PmpcSettings | None = None,
                      smooth: bool = True) -> np.ndarray:
    """The reference at ``tau_s`` ahead of the newest of its ``past`` samples
    (oldest first, ``dt_s`` apart), never below 0.

    Only the samples after the last jump count (a first difference more than
    ``jump_mpa`` from the median difference: a step). Of these, the newest
    ``window`` are fitted:

    1. a parabola (least squares), kept where it leaves at most
       ``curvature_gate`` of a straight line's squared residual and its own
       RMS residual is at most ``fit_tol_mpa`` (a smooth curve);
    2. else a straight line, where its RMS residual is at most ``fit_tol_mpa``;
    3. else, where the newest three or more samples lie exactly on one line
       and the ones up to them on another (a corner of a piecewise-straight
       reference, seen from two samples after it), the newest line;
    4. else (a noisy or quantised reference, such as a pedal's) a ramp at
       the smaller of two secant rates, through all the samples
       kept (up to ``rate_window``: its noise averaged out) and through the
       newest ``window`` (it ends sooner where the reference stops); no ramp
       where the two disagree in sign.

    The newest value is held where fewer than 3 samples follow the jump.
    ``smooth=False`` (a pedal's reference, quantised by the pedal's sensor
    and eq 22) skips 1 and 3: a dip of one quantisation step over a few
    samples fits a parabola that curves away.

    Examples
    --------
    A parabola is continued exactly:

    >>> tt = np.arange(9) * 0.01
    >>> p = predict_reference(1.0 + 2.0 * tt + 5.0 * tt**2, 0.01, np.array([0.05]))
    >>> round(float(p[0]), 6) == round(1.0 + 2.0 * 0.13 + 5.0 * 0.13**2, 6)
    True

    After a step the new value is held:

    >>> predict_reference(np.array([0.0] * 7 + [8.0, 8.0]), 0.01, np.array([0.1]))
    array([8.])
    """
    s = settings if settings is not None else PmpcSettings()
    r = np.asarray(past, dtype=float)[-s.rate_window:]
    if r.size >= 2:
        dr = np.diff(r)
        jumps = np.flatnonzero(np.abs(dr - np.median(dr)) > s.jump_mpa)
        if jumps.size:
            r = r[jumps[-1] + 1:]
    if r.size < 3:
        return np.full(tau_s.shape, max(float(r[-1]), 0.0))
    w = r[-s.window:]
    n = w.size
    t = (np.arange(n) - (n - 1)) * dt_s
    tol = n * s.fit_tol_mpa ** 2
    line = np.polyfit(t, w, 1)
    sse_line = float(np.sum((np.polyval(line, t) - w) ** 2))
    if n >= 5 and smooth:
        quad = np.polyfit(t, w, 2)
        sse_quad = float(np.sum((np.polyval(quad, t) - w) ** 2))
        # a straight reference leaves the line no residual beyond rounding
        if sse_quad <= tol and sse_line > 1e-12 * max(1.0, float(np.sum(w * w))) \
                and sse_quad <= s.curvature_gate * sse_line:
            return np.maximum(np.polyval(quad, tau_s), 0.0)
    if sse_line <= tol:
        return np.maximum(np.polyval(line, tau_s), 0.0)
    if n >= 5 and smooth:
        # a corner of a piecewise-straight reference: the newest k >= 3 samples on one
        # line (no second difference), those up to the corner (the corner's sample
        # shared) on another
        scale = max(1.0, float(np.max(np.abs(w))))
        dd = np.abs(w[2:] - 2.0 * w[1:-1] + w[:-2]) <= 1e-9 * scale
        m = 0
        while m < dd.size and dd[dd.size - 1 - m]:
            m += 1
        k = m + 2                                  # the newest line's samples
        if 3 <= k <= n - 1:
            old = w[:n - k + 1]
            to = t[:n - k + 1]
            lo = np.polyfit(to, old, 1)
            if float(np.sum((np.polyval(lo, to) - old) ** 2)) <= old.size * (1e-6 * scale) ** 2:
                rate = (w[-1] - w[-2]) / dt_s
                return np.maximum(w[-1] + rate * tau_s, 0.0)
    # the secant over the long window averages the noise out; the one over the
    # fit's window ends sooner where the reference stops: take the smaller rate,
    # none where they disagree in sign
    long_rate = (r[-1] - r[0]) / ((r.size - 1) * dt_s)
    short_rate = (w[-1] - w[0]) / ((n - 1) * dt_s)
    rate = (math.copysign(min(abs(long_rate), abs(short_rate)), long_rate)
            if long_rate * short_rate > 0.0 else 0.0)
    return np.maximum(r[-1] + rate * tau_s, 0.0)


@jitable
def _run(P: Any, X: Any, bufq: Any, bufx: Any, Xw: Any, bq: Any, bx: Any, out: Any,
         um: float, uv: float, fut: Any, n_h: int, n: int, d: float, band: float,
         band_above: float,
         floor: float) -> tuple[float, bool, float, float]:  # pragma: no cover - jit
    """Hold ``(um, uv)`` over the horizon's ``n_h`` ticks from the model's state,
    then both off up to tick ``n`` (the tail; ``n <= len(fut)``): over the
    horizon the summed squared error and whether it stays inside the dead
    zone; the error at tick ``n``; the highest pressure ``y + d`` in the tail
    (``-inf`` without one)."""
    Xw[:] = X
    bq[:] = bufq
    bx[:] = bufx
    _advance(P, Xw, bq, bx, um, uv, n_h, out, 0)
    if n > n_h:
        _advance(P, Xw, bq, bx, 0.0, 0.0, n - n_h, out, n_h)
    c = 0.0
    inside = True
    e_h = 0.0
    for j in range(n_h):
        e_h = out[j, OUTPUT_Y] * 1e-6 + d - fut[j]
        c += e_h * e_h
        if inside and (e_h > max(band_above * fut[j], floor)
                       or -e_h > max(band * fut[j], floor)):
            inside = False
    e = e_h
    tail_max = -np.inf
    for j in range(n_h, n):
        y = out[j, OUTPUT_Y] * 1e-6 + d
        tail_max = max(tail_max, y)
        e = y - fut[j]
    return c, inside, e, tail_max


def _choose(P: Any, X: Any, bufq: Any, bufx: Any, Xw: Any, bq: Any, bx: Any, out: Any,
            cm: Any, cv: Any, fut: Any, n_h: int, n_c: int, d: float, m_prev: float,
            v_prev: float,
            start_cost: float, open_cost: float, dt: float, band: float, band_above: float,
            floor: float, latch_mpa: float, coast_margin: float) -> int:  # pragma: no cover - jit
    """Index of the candidate ``(cm[i], cv[i])`` to send (module notes).

    ``fut`` runs ``n_h`` ticks of horizon and then the tail; candidate 0 is
    both off or the one held valve. Both off is sent where it keeps the
    prediction inside the dead zone over the horizon, unless an actuator runs
    and holding would leave the pressure on its side of the reference at the
    tail's end (eq 40's latch). That actuator then keeps running, at the
    cheapest level; otherwise the cheapest candidate wins, its cost over the
    horizon alone. The coast check: a motor level runs only where one period
    of it (``n_c`` ticks), then both off, keeps the pressure in the rest of
    ``fut`` at or below the highest predicted reference (plus
    ``coast_margin`` where the prediction is held); where both off already
    pass that in the tail, no level runs. Where every candidate is refused,
    candidate 0.
    """
    n = fut.shape[0]
    top = np.max(fut)
    if top - np.min(fut) <= floor:
        top += coast_margin
    latch_m = False
    latch_v = False
    no_motor = False
    if cm[0] == 0.0 and cv[0] == 0.0:
        _, inside, e_end, tail_max = _run(P, X, bufq, bufx, Xw, bq, bx, out, 0.0, 0.0, fut,
                                          n_h, n, d, band, band_above, floor)
        no_motor = n > n_h and tail_max > top
        latch_m = m_prev > 0.0 and e_end < latch_mpa and not no_motor
        latch_v = v_prev > 0.0 and e_end > -latch_mpa
        if inside and not (latch_m or latch_v):
            return 0
    best = -1
    best_cost = 0.0
    for i in range(cm.shape[0]):
        if (latch_m and cm[i] == 0.0) or (latch_v and cv[i] == 0.0):
            continue
        if no_motor and cm[i] > 0.0:
            continue
        if cm[i] > 0.0 and n > n_h:
            # run for one period, then stopped: a coast past the reference is committed
            _, _, _, tail_max = _run(P, X, bufq, bufx, Xw, bq, bx, out, cm[i], cv[i], fut,
                                     n_c, n, d, band, band_above, floor)
            if tail_max > top:
                continue
        c, _, _, _ = _run(P, X, bufq, bufx, Xw, bq, bx, out, cm[i], cv[i], fut, n_h, n_h,
                          d, band, band_above, floor)
        c *= dt
        if cm[i] > 0.0 and m_prev <= 0.0:
            c += start_cost
        if cv[i] > 0.0 and v_prev <= 0.0:
            c += open_cost
        if best < 0 or c < best_cost:
            best = i
            best_cost = c
    return best if best >= 0 else 0         # every motor level would coast past: off


def _compile(fn: Any) -> Any:
    if not USE_NUMBA:
        return fn
    from ehb.jit import njit_cached

    return njit_cached(fn, depends=("ehb.plant.embed", "ehb.plant.kernel", "ehb.jit"), nogil=True)


_choose_fn = _compile(_choose)


@dataclass
class PhysicalMPC:
    """Physical-model predictive control of both actuators (module notes).

    Parameters
    ----------
    params : PlantParams
        The unit's physical parameters, as fitted to its bench record
        (``ehb.ident.physical.fit_physical(...).params``); its sensor's noise
        is not used, its zero error (``sensor.pressure_offset_mpa``) is
        subtracted from the readings.
    settings : PmpcSettings
    name : str

    Examples
    --------
    >>> from ehb.sim import make_maneuver, simulate
    >>> p = PlantParams()
    >>> ctrl = PhysicalMPC(p)
    >>> result = simulate(make_maneuver("step", target_mpa=5.0), ctrl, p)
    >>> bool(abs(result.pressure[-1] - 5.0) < 0.1)
    True
    """

    params: PlantParams
    settings: PmpcSettings = field(default_factory=PmpcSettings)
    name: str = "pmpc"

    def __post_init__(self) -> None:
        s = self.settings
        self.dt_s = s.dt_s
        p = self.params
        self.sensor_zero_mpa = float(p.sensor.pressure_offset_mpa)
        self._n_ctrl = int(round(s.dt_s / p.solver.plant_dt_s))
        if abs(self._n_ctrl * p.solver.plant_dt_s - s.dt_s) > 1e-12 or self._n_ctrl < 1:
            raise ValueError(f"dt_s = {s.dt_s!r} s must be a whole number of plant ticks "
                             f"({p.solver.plant_dt_s:g} s)")
        horizon = (s.horizon_s if s.horizon_s is not None
                   else p.line.tube_delay_s + p.wheel.gap_delay_s + s.horizon_extra_s)
        self.horizon_s = max(horizon, s.dt_s)
        self._n_h = int(round(self.horizon_s / p.solver.plant_dt_s))
        self._n_t = int(round(s.tail_s / p.solver.plant_dt_s))
        self._band_above = s.band if s.band_above is None else s.band_above
        carrier = max(1, int(round(1.0 / (p.valve.pwm_frequency_hz * s.dt_s))))
        self.valve_every = s.valve_every if s.valve_every is not None else carrier
        self._range = float(p.sensor.pressure_range_mpa)
        self._model = Plant(p)
        self._work = Plant(p)
        self._trace = PlantTrace(max(self._n_h + self._n_t, self._n_ctrl))
        # both off; the motor's levels with the valve shut; the valve's with the motor off
        nm, nv = len(s.motor_levels), len(s.valve_levels)
        self._cm_all = np.concatenate([[0.0], s.motor_levels, np.zeros(nv)])
        self._cv_all = np.concatenate([[0.0], np.zeros(nm), s.valve_levels])
        # between carrier periods with the valve shut: both off and the motor's levels
        self._cm_shut, self._cv_shut = self._cm_all[:1 + nm], self._cv_all[:1 + nm]
        self._tau = np.arange(1, self._n_h + self._n_t + 1) * p.solver.plant_dt_s
        self.reset()

    def reset(self) -> None:
        """Model at rest, no disturbance, no reference history."""
        self._model.reset()
        self._d = 0.0
        self._k = 0
        self._m = 0.0
        self._v = 0.0
        self._past: list[float] = []

    @property
    def disturbance_mpa(self) -> float:
        """The observer's output disturbance ``d`` now (MPa)."""
        return self._d

    def _candidates(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        # the carrier's phase from the time, not a count: a reset mid-run (a bench's
        # safe hold) keeps it
        if int(round(t_s / self.dt_s)) % self.valve_every == 0:
            return self._cm_all, self._cv_all
        # between valve carrier periods: the valve is held, the motor chosen
        # (a valve held open keeps the motor off)
        if self._v > 0.0:
            return np.zeros(1), np.array([self._v])
        return self._cm_shut, self._cv_shut

    def step(self, t_s: float, pressure_ref_mpa: float, pressure_mpa: float,
             pedal: PedalInput | None = None) -> PwmCommand:
        """One period: observer, reference prediction, the cheapest candidate."""
        s = self.settings
        zero = self.sensor_zero_mpa
        y_model = self._model.pressure_mpa
        if self._k == 0 and math.isfinite(pressure_mpa) and pressure_mpa - zero > START_MPA:
            # a run that starts under pressure: the model starts there too (a reading
            # of a few noise widths at rest is left to the observer)
            self._model.reset(min(pressure_mpa - zero, 50.0))
            y_model = self._model.pressure_mpa
        seen = max(y_model + zero + self._d, 0.0)
        # a reading clipped at 0 against a prediction clipped there says nothing, nor
        # does one at the sensor's full scale, nor a missing one (NaN)
        informative = (math.isfinite(pressure_mpa) and pressure_mpa < self._range
                       and not (pressure_mpa <= 0.0 and seen <= 0.0))
        if informative:
            self._d += s.observer_gain * (pressure_mpa - seen)
        self._past.append(float(pressure_ref_mpa))
        if len(self._past) > s.rate_window:          # window <= rate_window (settings)
            del self._past[0]
        # a reference from the pedal chain is quantised: no curvature read into it
        fut = predict_reference(np.array(self._past), s.dt_s, self._tau, s,
                                smooth=pedal is None)
        cm, cv = self._candidates(t_s)
        P, X, bufq, bufx, _ = kernel_arrays(self._model, self._trace)
        _, Xw, bq, bx, out = kernel_arrays(self._work, self._trace)
        i = int(_choose_fn(P, X, bufq, bufx, Xw, bq, bx, out, cm, cv, fut,
                           self._n_h, self._n_ctrl, self._d, self._m, self._v,
                           s.start_cost, s.open_cost, self._model.dt_s, s.band,
                           self._band_above, s.floor_mpa, s.latch_mpa, s.coast_margin_mpa))
        self._m, self._v = float(cm[i]), float(cv[i])
        self._model.advance_into(self._m, self._v, self._n_ctrl, self._trace, 0)
        self._k += 1
        return PwmCommand(self._m, self._v)
