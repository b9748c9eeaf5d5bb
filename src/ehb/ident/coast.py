"""The coast gain: how far the pressure really rises after the motor stops, against the model.

The bench record's plan ends each pressurising run to 8 MPa with a rest: the
motor stops and valve 6 stays closed, and the pressure goes on rising (the
flow already in the brake tube, the motor's run-down). At each such stop
:func:`coast_gain` compares

* the measured coast, ``c_m``: the highest 5-sample mean of the pressure in
  the ``settle_s`` after the stop, minus the pressure at the stop, with
* the model's coast, ``c_p``: the free response of the identified
  pressurising stage with zero input from the stop on
  (``ehb.control.coast.free_response_peak``), its highest value minus the
  pressure at the stop, from the record's own past inputs and pressures, as the
  controller sees them at that step,

and returns the least-squares ratio ``kappa = sum(c_m c_p) / sum(c_p^2)``.
``ehb.control.coast.CoastStop`` scales the model's coast by it. Stops whose
model coast is below ``min_coast_mpa`` (nothing to scale), where the motor
starts again or the valve acts within ``settle_s`` are left out; fewer than
``min_stops`` stops, or a ratio outside (0, 3] (the coast stop's range: a
model that does not hold the coast at all), give no gain.

A record whose stops reach over a range of the model's predicted ends (the
end ``e = y + c_p`` a stop predicts before any gain) gives the gain a
*schedule* as well: the bench plan's coast runs (``ehb.ident.bench``, from
30 ms pulses to stops at 4 MPa) stop where the model predicts ends of about 1
to 8 MPa, the runs to 8 MPa at 10-15 MPa, and on the ``wide`` family the
true coast is well below the model's at the low end (0.15-0.75 of it at the
lowest knot on ``design`` variants 0-35, taking one ratio per group of stops)
and 0.7-1.0 of it at the high end (docs/model.md §28). The gain is a smooth
function of ``ln e``, ``c_m = (t0 + t1 ln e + t2 ln^2 e) c_p``, fitted by least
squares over every stop (ends above ``SCHEDULE_MIN_END_MPA``): the
quadratic was chosen on the family's ``design`` variants over one gain per
group of stops (too rough: a group is one or two stops) and over a line or
a cubic. It is stored at knots: the stops sorted by ``e`` and grouped where
consecutive ends lie less than ``SCHEDULE_GROUP`` apart in ``ln e``, a knot at
each group's geometric mean. The schedule is kept when its knots span at
least a factor ``SCHEDULE_SPAN`` (2) in ``e`` and the curve stays in (0, 3]
there; the runs to 8 MPa alone never span it, so a record without coast runs
has the one gain as before. The one gain is the least-squares ratio over all
stops, the coast runs' included. The coast stop's full rise interpolates the
schedule in ``ln e`` between its knots and holds it at its ends
(``CoastStop``), since those stops are what it measures: full PWM from rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ehb.control.coast import (
    HORIZON_S,
    MAX_GAIN,
    check_schedule,
    peak_pressure_mpa,
    schedule_problem,
)
from ehb.ident.data import Dataset
from ehb.lti import ARXModel
from ehb.maps import InputMap, OutputMap
from ehb.tomlfile import toml_float as _f
from ehb.tomlfile import toml_floats as _fs


@dataclass(frozen=True)
class CoastGain:
    """The coast gain and what it rests on.

    Attributes
    ----------
    gain : float
        ``kappa``: the measured coast over the model's (least squares).
    stops : int
        How many motor stops it is measured on.
    ratio_min, ratio_max : float
        The smallest and largest ratio ``c_m / c_p`` of one stop.
    schedule_end_mpa, schedule_gain : tuple of float
        The schedule's knots (module notes): the model's predicted ends,
        increasing, and the gain at each; both empty when the record has none.
    schedule_refused : str
        Why the record's stops gave no schedule (``SCHEDULE_REFUSALS``): ``""``
        where there is one or nothing was measured (a model file keeps no
        reason), ``"few"`` fewer than three stops end above
        ``SCHEDULE_MIN_END_MPA``, ``"span"`` their ends span less than
        ``SCHEDULE_SPAN``, ``"range"`` the curve fitted to them leaves (0,
        MAX_GAIN] at a knot. Not compared: the same gain and schedule are equal
        whatever was said of them.
    """

    gain: float
    stops: int
    ratio_min: float
    ratio_max: float
    schedule_end_mpa: tuple[float, ...] = ()
    schedule_gain: tuple[float, ...] = ()
    schedule_refused: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        check_schedule(self.schedule_end_mpa, self.schedule_gain)
        if self.schedule_refused not in SCHEDULE_REFUSALS:
            raise ValueError(f"schedule_refused must be one of {SCHEDULE_REFUSALS}, got "
                             f"{self.schedule_refused!r}")
        if self.schedule_refused and self.schedule_end_mpa:
            raise ValueError("a coast gain with a schedule has no refusal: give "
                             "schedule_refused=''")


#: consecutive predicted ends less than this apart in ln e (about 10 %) are one knot
SCHEDULE_GROUP = 0.1
#: a schedule's knots must span at least this factor in the predicted end
SCHEDULE_SPAN = 2.0
#: stops whose predicted end is at or below this (MPa) are left out of the schedule
SCHEDULE_MIN_END_MPA = 0.1
#: why a record's stops give no schedule (``CoastGain.schedule_refused``)
SCHEDULE_REFUSALS = ("", "few", "span", "range")


def _schedule(ends: np.ndarray, cp: np.ndarray,
              cm: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...], str]:
    """The schedule's knots and gains from the stops' predicted ends and coasts (module
    notes), and ``""``; both empty where the ends are too few or do not span
    ``SCHEDULE_SPAN`` or the curve leaves (0, MAX_GAIN], with why
    (``SCHEDULE_REFUSALS``)."""
    use = ends > SCHEDULE_MIN_END_MPA
    ends, cp, cm = ends[use], cp[use], cm[use]
    if ends.size < 3:
        return (), (), "few"
    le = np.log(ends)
    order = np.argsort(le, kind="stable")
    groups: list[list[int]] = [[int(order[0])]]
    for j in range(1, le.size):
        if le[order[j]] - le[order[j - 1]] < SCHEDULE_GROUP:
            groups[-1].append(int(order[j]))
        else:
            groups.append([int(order[j])])
    lk = np.array([np.mean(le[g]) for g in groups])
    if lk.size < 2 or lk[-1] - lk[0] < np.log(SCHEDULE_SPAN):
        return (), (), "span"
    # c_m = (t0 + t1 ln e + t2 ln^2 e) c_p, least squares over every stop
    theta, *_ = np.linalg.lstsq(np.column_stack([cp, cp * le, cp * le ** 2]), cm, rcond=None)
    gains = theta[0] + theta[1] * lk + theta[2] * lk ** 2
    if not np.all((gains > 0.0) & (gains <= MAX_GAIN)):
        return (), (), "range"
    return tuple(float(x) for x in np.exp(lk)), tuple(float(x) for x in gains), ""


def coast_gain(ds: Dataset, model: ARXModel, input_map: InputMap | None,
               output_map: OutputMap | None = None, settle_s: float = 0.3,
               min_coast_mpa: float = 0.2, min_stops: int = 3) -> CoastGain | None:
    """The coast gain of ``model`` on the record ``ds`` (module notes); ``None``
    when the record holds fewer than ``min_stops`` usable stops.

    ``ds`` is sampled at the model's interval (``Dataset.resample``);
    ``input_map`` ``None`` takes the PWM column as the linearised input.
    """
    if abs(ds.dt_s - model.ts_s) > 1e-9 * model.ts_s:
        raise ValueError(f"the record is sampled every {ds.dt_s} s, the model every "
                         f"{model.ts_s} s: resample it first (Dataset.resample)")
    um, uv, y = ds.motor_pwm, ds.valve_pwm, ds.pressure
    u = um if input_map is None else np.asarray(input_map(um), dtype=float)
    z = y if output_map is None else np.asarray(output_map(y), dtype=float)
    settle = max(5, round(settle_s / model.ts_s))
    horizon = max(1, round(HORIZON_S / model.ts_s))     # as the coast stop's
    past = max(model.na, model.nb + model.delay_samples) + 1
    smooth = np.convolve(y, np.ones(5) / 5.0, mode="valid")   # smooth[i]: mean of y[i:i+5]
    measured, predicted, ends = [], [], []
    for k in np.flatnonzero((um[1:] == 0.0) & (um[:-1] > 0.0)) + 1:
        if k < past or k + settle > y.size:
            continue
        if np.any(um[k:k + settle] != 0.0) or np.any(uv[k - past:k + settle] != 0.0):
            continue                    # the motor restarts, or the valve acts
        peak = peak_pressure_mpa(model.a.tolist(), model.b.tolist(), model.delay_samples,
                                 output_map, z[k - past:k + 1].tolist(), u[k - past:k].tolist(),
                                 horizon)
        c_p = peak - y[k]
        if c_p < min_coast_mpa:
            continue
        measured.append(float(np.max(smooth[k:k + settle - 4])) - y[k])
        predicted.append(c_p)
        ends.append(peak)
    if len(predicted) < min_stops:
        return None
    cm, cp = np.array(measured), np.array(predicted)
    ratio = cm / cp
    gain = float(cm @ cp / (cp @ cp))
    if not 0.0 < gain <= MAX_GAIN:
        return None
    knots, gains, refused = _schedule(np.array(ends), cp, cm)
    return CoastGain(gain, int(cp.size), float(ratio.min()), float(ratio.max()), knots, gains,
                     refused)


def coast_lines(stage: str, c: CoastGain) -> list[str]:
    """The model file's ``[STAGE.coast]`` table."""
    return ["", f"[{stage}.coast]",
            "# how far the pressure rose after the record's motor stops, against the",
            "# model's free response (ehb.control.coast); docs/model.md §28",
            f"gain = {_f(c.gain)}  # measured coast / the model's (least squares)",
            f"stops = {c.stops}  # motor stops it is measured on",
            f"ratio_min = {_f(c.ratio_min)}  # the smallest ratio of one stop",
            f"ratio_max = {_f(c.ratio_max)}  # the largest"] + ([
                "# the gain scheduled on the model's predicted end (the coast runs' stops):",
                "# the coast stop's full rise interpolates it in ln(end)",
                f"schedule_end_mpa = {_fs(list(c.schedule_end_mpa))}",
                f"schedule_gain = {_fs(list(c.schedule_gain))}"] if c.schedule_end_mpa else [])


def read_coast(r: Any) -> CoastGain:
    """``[STAGE.coast]`` from a model file (``r``: its ``ehb.tomlfile.Reader``)."""
    r.unknown({"gain", "stops", "ratio_min", "ratio_max", "schedule_end_mpa", "schedule_gain"})
    gain = r.number("gain")
    if not 0.0 < gain <= MAX_GAIN:
        raise r.fail("gain", f"must lie in (0, {MAX_GAIN:g}], got {gain!r}")
    lo, hi = r.number("ratio_min"), r.number("ratio_max")
    tol = 1e-9 * max(1.0, abs(gain))
    if not lo - tol <= gain <= hi + tol:
        # the least-squares gain is a weighted mean of the stops' ratios
        raise r.fail("gain", f"= {gain!r} lies outside its stops' ratios [{lo!r}, {hi!r}]")
    ends: tuple[float, ...] = ()
    gains: tuple[float, ...] = ()
    if "schedule_end_mpa" in r.table or "schedule_gain" in r.table:
        fix = ("; write the file again with ehb identify, or delete both schedule keys for "
               "the one gain")
        ends = tuple(r.floats("schedule_end_mpa", min_len=2).tolist())
        gains = tuple(r.floats("schedule_gain", min_len=2).tolist())
        problem = schedule_problem(ends, gains)
        if problem is not None:
            key = "schedule_end_mpa" if problem[0] == "ends" else "schedule_gain"
            raise r.fail(key, f"is not part of a schedule: {problem[1]}{fix}")
    return CoastGain(gain, r.integer("stops", lo=1), lo, hi, ends, gains)
