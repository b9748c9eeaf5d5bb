"""Identifying the two stages of the EHB the paper's way (eqs 9, 13-18).

Pressurising (10 ms): Hammerstein-ARX ``A y(k) = B u(k-1-d)`` with ``u = f_m(v)``,
fitted on the records in which valve 6 is closed and the motor runs.
Depressurising (20 ms): the log model ``(1 - z^-1) ln y(k) = b uv(k-1-d)`` (eq 18)
with ``uv = f_v(v)``, on the records in which the motor is off and the pressure
is above ``floor_mpa``.

The delay ``d`` is chosen by the smallest one-step prediction error over the
candidates (Figure 7); the cross-correlation of the input and output increments
is returned too. The fit is MATLAB ``compare``'s, on free-run simulation of
records held out from estimation (every third record) when there are three or
more, else on the estimation records (and said so).

Output map (Hammerstein-Wiener, docs/model.md §26): the pressurising stage is
also fitted on ``z = g(y)`` for each ``(a, psi)`` of ``OUTPUT_MAP_GRID``
(``ehb.maps.OutputMap``); the model is the one in ``z`` with the best fit of the
*pressure* (free run in ``z``, mapped back by ``g^-1``) when that fit beats the
linear stage's by at least ``OUTPUT_MAP_MIN_GAIN`` percentage points, else the
linear stage (``output_map=None``).

Records after the motor stops (docs/model.md §27): the paper's records end when
the motor stops, so the model never sees the pressure that keeps arriving after
it (the rotor coasting down, the fluid in the lines). Each pressurising record
may run on for ``tail`` seconds after the last motor sample, while valve 6 stays
closed; the stage is identified for each tail of ``PRESSURIZE_TAILS_S`` and the
model kept is the one whose free run best fits the validation records *with
the longest tail* (the rise and what follows the stop), the shortest tail
unless a longer one beats it by ``TAIL_MIN_GAIN`` points.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ehb.ident.arx import ARXModel, fit_percent
from ehb.ident.coast import CoastGain, coast_gain
from ehb.ident.data import DataError, Dataset
from ehb.ident.estimators import RLS, StackedRecords, batch_ls
from ehb.ident.hammerstein import estimate_motor_map, estimate_valve_map
from ehb.ident.zero import SensorZero, sensor_zero
from ehb.maps import InputMap, OutputMap

PRESSURIZE_TS_S = 0.01
DEPRESSURIZE_TS_S = 0.02
#: the pressurising model's orders without ``na``/``nb`` (eq 17: A of 2nd order, two B terms)
PRESSURIZE_NA, PRESSURIZE_NB = 2, 2
#: the estimators: batch least squares (the default) and RLS (eqs 15-16)
METHODS = ("ls", "rls")
DEFAULT_METHOD = "ls"
#: the output maps tried: ``a`` (low-pressure compliance, a multiple of the
#: high-pressure one) x ``psi`` (MPa, where it fades), docs/model.md §26
OUTPUT_MAP_A = (0.5, 1.0, 2.0, 4.0)
OUTPUT_MAP_PSI_MPA = (0.5, 1.0, 2.0)
OUTPUT_MAP_GRID = tuple((a, psi) for a in OUTPUT_MAP_A for psi in OUTPUT_MAP_PSI_MPA)
#: a map is taken only when it raises the validation fit by this much (points):
#: less is within what a different noise record changes
OUTPUT_MAP_MIN_GAIN = 1.0
#: how long a pressurising record may run on after the motor stops (s, valve 6 closed):
#: the candidates, the paper's (none) first (module notes; docs/model.md §27)
PRESSURIZE_TAILS_S = (0.0, 0.2, 0.4)
#: a longer tail is taken only when it raises the judged fit by this much (points)
TAIL_MIN_GAIN = 1.0


@dataclass(frozen=True)
class StageResult:
    """An identified stage: the model, its delay search, fit and input map."""

    stage: str
    model: ARXModel
    fit_percent: float
    fit_data: str
    delay_errors: dict[int, float]
    xcorr: np.ndarray
    input_map: InputMap | None
    records: list[tuple[np.ndarray, np.ndarray]] = field(repr=False)
    validation: list[int] = field(repr=False)
    method: str = "ls"
    #: the pressurising stage's output map ``z = g(y)`` (None: linear, ``z = y``)
    output_map: OutputMap | None = None
    #: the linear stage's fit (%) when an output map was taken, for comparison
    fit_percent_linear: float | None = None
    #: how long the records ran on after the motor stopped (s; pressurising stage)
    tail_s: float = 0.0
    #: each tail tried (s) -> the fit (%) of its model on the longest-tail validation
    #: records (None: one tail given)
    tail_fits: dict[float, float] | None = None
    #: the pressurising stage's coast gain on the record's motor stops
    #: (``ehb.ident.coast``; None: too few stops in the record, or the release stage)
    coast: CoastGain | None = None
    #: the pressure sensor's zero at the record's first rest (``ehb.ident.zero``;
    #: None: no rest before the first command, or the release stage)
    sensor_zero: SensorZero | None = None

    def simulate(self, u: np.ndarray, y0: float = 0.0) -> np.ndarray:
        """The model's free-run pressure for input ``u`` (from rest at ``y0`` for the
        release stage; through the output map for the pressurising one)."""
        if self.stage != "pressurize":
            return simulate_log_model(self.model, u, y0)
        z = self.model.simulate(u)
        return z if self.output_map is None else self.output_map.inverse(z)

    def to_dict(self) -> dict[str, Any]:
        m = self.model
        out: dict[str, Any] = {
            "stage": self.stage,
            "a": m.a.tolist(),
            "b": m.b.tolist(),
            "delay_samples": m.delay_samples,
            "delay_s": m.delay_samples * m.ts_s,
            "ts_s": m.ts_s,
            "fit_percent": self.fit_percent,
            "fit_data": self.fit_data,
            "method": self.method,
            "prediction_rms_by_delay": {str(k): v for k, v in self.delay_errors.items()},
        }
        if self.stage == "pressurize":
            out["poles"] = [float(p.real) if abs(p.imag) < 1e-12 else [p.real, p.imag]
                            for p in m.poles()]
            out["static_gain"] = m.static_gain()
        if self.input_map is not None:
            out["input_map"] = {"v": self.input_map.v.tolist(), "u": self.input_map.u.tolist()}
        if self.stage == "pressurize":
            g = self.output_map
            out["output_map"] = (None if g is None else
                                 {"a": g.a, "psi_mpa": g.psi_mpa,
                                  "fit_percent_linear": self.fit_percent_linear})
            out["tail_s"] = self.tail_s
            out["tail_fit_percent"] = (None if self.tail_fits is None else
                                       {f"{k:g}": v for k, v in self.tail_fits.items()})
            c, z = self.coast, self.sensor_zero
            out["coast"] = None if c is None else asdict(c)
            out["sensor_zero"] = (None if z is None else
                                  {**asdict(z), "correction_mpa": z.correction_mpa})
        return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal index ranges [i0, i1) where ``mask`` holds."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def pressurize_records(ds: Dataset, pre: int, tail: int = 0) -> list[tuple[int, int]]:
    """Records for the pressurising model: valve closed, from ``pre`` samples
    before the motor starts to the last sample with the motor on (+1), and
    ``tail`` samples more while the valve stays closed. Which records there are
    does not depend on ``tail`` (each is judged long enough without it), so the
    records of two tails pair up one to one."""
    out = []
    for i0, i1 in _runs(ds.valve_pwm == 0.0):
        on = np.flatnonzero(ds.motor_pwm[i0:i1] > 0.0)
        if on.size == 0:
            continue
        a = max(i0, i0 + int(on[0]) - pre)
        b = min(i1, i0 + int(on[-1]) + 2)
        if b - a > pre + 5:
            out.append((a, min(i1, b + tail)))
    return out


def depressurize_records(ds: Dataset, floor_mpa: float, pre: int,
                         settle: int) -> list[tuple[int, int]]:
    """Records for the release model: motor off (for ``settle`` samples before the
    record starts, so the pump's delayed flow has arrived), pressure above the
    floor, the valve active somewhere in the record."""
    out = []
    for i0, i1 in _runs(ds.motor_pwm == 0.0):
        i0 += settle
        for j0, j1 in _runs(ds.pressure[i0:i1] > floor_mpa):
            a, b = i0 + j0, i0 + j1
            if b - a > pre + 5 and np.any(ds.valve_pwm[a:b] > 0.0):
                out.append((a, b))
    return out


def _too_short(spans: list[tuple[int, int]], delay: int | None, pre: int,
               ts_s: float) -> str:
    """The end of the no-record message when records exist but are too short for ``delay``."""
    if delay is None or not spans:
        return ""
    longest = max(b - a for a, b in spans)
    return (f" long enough for --delay {delay}: each record needs more than {pre + 5} "
            f"samples at {ts_s * 1e3:g} ms, the longest has {longest}; give a smaller --delay "
            "or longer records")


def _split(n: int) -> tuple[list[int], list[int], str]:
    if n >= 3:
        val = [i for i in range(n) if i % 3 == 2]
        return [i for i in range(n) if i % 3 != 2], val, "validation"
    return list(range(n)), list(range(n)), "estimation"


def xcorr(records: list[tuple[np.ndarray, np.ndarray]], max_lag: int) -> np.ndarray:
    """Normalised cross-correlation of input and output increments (Figure 7).

    ``r(l) = sum_k du(k) dy(k+l)`` summed within each record (never across two),
    for lags 0..``max_lag``; for step inputs it follows the impulse response, so
    it stays near zero up to the dead time and rises after it.
    """
    num = np.zeros(max_lag + 1)
    suu = syy = 0.0
    for u, y in records:
        du, dy = np.diff(u), np.diff(y)
        suu += float(du @ du)
        syy += float(dy @ dy)
        for lag in range(min(max_lag + 1, du.size)):
            num[lag] += float(du[:du.size - lag] @ dy[lag:])
    return num / (np.sqrt(suu * syy) or 1.0)


def _estimate(Phi: np.ndarray, Y: np.ndarray, method: str) -> np.ndarray:
    """``theta`` by batch LS (``"ls"``) or RLS with lambda_f = 1, P(0) = 10^6 I (``"rls"``)."""
    if method == "ls":
        return batch_ls(Phi, Y)
    if method == "rls":
        est = RLS(Phi.shape[1], lambda_f=1.0, P0=1e6)
        for phi, y in zip(Phi, Y, strict=True):
            est.update(phi, y)
        return est.theta
    raise ValueError(f"unknown estimation method {method!r}; use 'ls' or 'rls'")


def _fit_pressurize(est: StackedRecords, val: list[tuple[np.ndarray, np.ndarray]], na: int,
                    nb: int, delays: list[int], method: str, g: OutputMap | None
                    ) -> tuple[ARXModel, dict[int, float], float]:
    """The ARX model on ``z = g(y)`` (``y`` for ``g = None``) of the estimation
    records ``est`` (joined once, in ``y``), its one-step RMS error per delay (in
    ``z``) and the fit (%) of the pressure on ``val``."""
    # each delay's rows by indexing; every map shares the records' input columns
    stacked = est if g is None else est.with_outputs([g(y) for _, y in est.records])
    errors: dict[int, float] = {}
    thetas: dict[int, np.ndarray] = {}
    for d in delays:
        Phi, Y = stacked.regressors(na, nb, d)
        th = _estimate(Phi, Y, method)
        thetas[d] = th
        errors[d] = float(np.sqrt(np.mean((Y - Phi @ th) ** 2)))
    d_best = min(errors, key=lambda k: errors[k])
    model = ARXModel.from_theta(thetas[d_best], na, d_best, PRESSURIZE_TS_S)
    y_val = np.concatenate([y for _, y in val])
    z_sim = np.concatenate([model.simulate(u) for u, _ in val])
    y_sim = z_sim if g is None else g.inverse(z_sim)
    return model, errors, fit_percent(y_val, y_sim)


def identify_pressurize(ds: Dataset, na: int = PRESSURIZE_NA, nb: int = PRESSURIZE_NB,
                        delay: int | None = None, linear_input: bool = False,
                        max_delay: int = 12, method: str = DEFAULT_METHOD,
                        output_map: bool = True, tail_s: float | None = None) -> StageResult:
    """The pressurising Hammerstein-ARX model at 10 ms (eq 17).

    ``delay=None`` searches 0..``max_delay``; ``method`` is ``"ls"`` (batch) or
    ``"rls"`` (eqs 15-16 with lambda_f = 1, P(0) = 10^6 I). ``output_map``
    searches the output maps of ``OUTPUT_MAP_GRID`` (module notes); ``False``
    fits the linear stage only, as the paper does. ``tail_s``: how long the
    records run on after the motor stops (s); ``None`` chooses among
    ``PRESSURIZE_TAILS_S`` (module notes), ``0`` is the paper's records.
    """
    if tail_s is not None and not (np.isfinite(tail_s) and 0.0 <= tail_s <= 5.0):
        raise ValueError(f"tail_s must lie in [0, 5] s, got {tail_s!r}")
    if tail_s is not None:
        tail_s = round(round(tail_s / PRESSURIZE_TS_S) * PRESSURIZE_TS_S, 9)   # whole samples
    zero = sensor_zero(ds)                  # on every reading of the first rest
    ds = ds.resample(PRESSURIZE_TS_S)
    fmap: InputMap | None = None
    if linear_input:
        u_all = ds.motor_pwm
    else:
        fmap, _ = estimate_motor_map(ds)
        u_all = np.asarray(fmap(ds.motor_pwm))
    args = (ds, u_all, fmap, na, nb, delay, max_delay, method, output_map)
    if tail_s is not None:
        return _with_measured(_pressurize_with_tail(*args, tail_s), ds, zero)
    results = [_pressurize_with_tail(*args, t) for t in PRESSURIZE_TAILS_S]
    # judged on the validation records with the longest tail: the rise, and after the stop
    longest = results[-1]
    judge = [longest.records[i] for i in longest.validation]
    y_val = np.concatenate([y for _, y in judge])
    fits = {t: fit_percent(y_val, np.concatenate([r.simulate(u) for u, _ in judge]))
            for t, r in zip(PRESSURIZE_TAILS_S, results, strict=True)}
    best = results[0]
    for t, r in zip(PRESSURIZE_TAILS_S[1:], results[1:], strict=True):
        if fits[t] >= max(fits[best.tail_s], fits[PRESSURIZE_TAILS_S[0]] + TAIL_MIN_GAIN):
            best = r
    return _with_measured(replace(best, tail_fits=fits), ds, zero)


def _with_measured(stage: StageResult, ds: Dataset, zero: SensorZero | None) -> StageResult:
    """``stage`` with what the record measured beside the model: its coast gain on the
    (resampled) record ``ds``, and the sensor's ``zero``."""
    return replace(stage, coast=coast_gain(ds, stage.model, stage.input_map, stage.output_map),
                   sensor_zero=zero)


def _pressurize_with_tail(ds: Dataset, u_all: np.ndarray, fmap: InputMap | None, na: int,
                          nb: int, delay: int | None, max_delay: int, method: str,
                          output_map: bool, tail_s: float) -> StageResult:
    """``identify_pressurize`` on records that run on ``tail_s`` after the motor stops."""
    # a given delay beyond the search range needs that much history in each record
    pre = max(na, nb + max(max_delay, delay or 0)) + 2
    spans = pressurize_records(ds, pre, round(tail_s / PRESSURIZE_TS_S))
    if not spans:
        raise DataError(f"{ds.source}: no pressurising record (motor on with valve 6 closed)"
                        + _too_short(pressurize_records(ds, 0), delay, pre, ds.dt_s))
    recs = [(u_all[a:b], ds.pressure[a:b]) for a, b in spans]
    est_i, val_i, fit_data = _split(len(recs))
    est = [recs[i] for i in est_i]
    val = [recs[i] for i in val_i]
    delays = [delay] if delay is not None else list(range(max_delay + 1))
    joined = StackedRecords(est)
    model, errors, fit = _fit_pressurize(joined, val, na, nb, delays, method, None)
    chosen: OutputMap | None = None
    fit_linear: float | None = None
    if output_map:
        best: tuple[float, OutputMap | None, ARXModel, dict[int, float]] = (fit, None, model,
                                                                             errors)
        for a, psi in OUTPUT_MAP_GRID:
            g = OutputMap(a, psi)
            m_g, e_g, f_g = _fit_pressurize(joined, val, na, nb, delays, method, g)
            if f_g > best[0]:
                best = (f_g, g, m_g, e_g)
        if best[1] is not None and best[0] >= fit + OUTPUT_MAP_MIN_GAIN:
            fit_linear = fit
            fit, chosen, model, errors = best
    return StageResult("pressurize", model, fit, fit_data, errors,
                       xcorr(est, max_delay + 5), fmap, recs, val_i, method, chosen,
                       fit_linear, tail_s)


def simulate_log_model(model: ARXModel, u: np.ndarray, y0: float) -> np.ndarray:
    """Free run of ``ln y(k) = ln y(k-1) + b uv(k-1-d)`` from ``y(0) = y0``."""
    b, d = float(model.b[0]), model.delay_samples
    inc = np.zeros(u.size)
    inc[1 + d:] = b * u[:u.size - 1 - d]
    return y0 * np.exp(np.cumsum(inc))


def identify_depressurize(ds: Dataset, delay: int | None = None, linear_input: bool = False,
                          max_delay: int = 6, floor_mpa: float = 0.3,
                          settle_s: float = 0.2, method: str = DEFAULT_METHOD) -> StageResult:
    """The release model ``(1 - z^-1) ln y(k) = b uv(k-1-d)`` at 20 ms (eq 18)."""
    ds = ds.resample(DEPRESSURIZE_TS_S)
    fmap: InputMap | None = None
    if linear_input:
        u_all = ds.valve_pwm
    else:
        fmap, _ = estimate_valve_map(ds)
        u_all = np.asarray(fmap(ds.valve_pwm))
    pre = max(max_delay, delay or 0) + 2
    settle = round(settle_s / ds.dt_s)
    spans = depressurize_records(ds, floor_mpa, pre, settle=settle)
    if not spans:
        raise DataError(f"{ds.source}: no release record (valve 6 active, motor off, "
                        f"pressure above {floor_mpa:g} MPa)"
                        + _too_short(depressurize_records(ds, floor_mpa, 0, settle), delay,
                                     pre, ds.dt_s))
    recs = [(u_all[a:b], ds.pressure[a:b]) for a, b in spans]
    est_i, val_i, fit_data = _split(len(recs))
    # Delta ln y(k) = b uv(k-1-d): an ARX in ln y with A = 1 - z^-1 fixed
    est = [(u, np.log(y)) for u, y in (recs[i] for i in est_i)]
    delays = [delay] if delay is not None else list(range(max_delay + 1))
    errors: dict[int, float] = {}
    b_by_d: dict[int, float] = {}
    stacked = StackedRecords(est)
    for d in delays:
        rows, Y1 = stacked.regressors(1, 1, d)
        # drop the fixed A: target ln y(k) - ln y(k-1), regressor u(k-1-d)
        Phi = np.ascontiguousarray(rows[:, 1:])
        Y = Y1 + rows[:, 0]
        th = _estimate(Phi, Y, method)
        b_by_d[d] = float(th[0])
        errors[d] = float(np.sqrt(np.mean((Y - Phi[:, 0] * th[0]) ** 2)))
    d_best = min(errors, key=lambda k: errors[k])
    model = ARXModel(np.array([-1.0]), np.array([b_by_d[d_best]]), d_best, DEPRESSURIZE_TS_S)
    y_val = np.concatenate([recs[i][1] for i in val_i])
    y_sim = np.concatenate([simulate_log_model(model, recs[i][0], recs[i][1][0]) for i in val_i])
    return StageResult("depressurize", model, fit_percent(y_val, y_sim), fit_data, errors,
                       xcorr([(u, -ly) for u, ly in est], max_delay + 5), fmap, recs, val_i,
                       method)
