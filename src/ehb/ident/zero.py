"""The pressure sensor's zero, measured where the record starts at rest.

A bench record starts with the brakes released: the motor off, valve 6
closed, no pressure in the wheels (the bench plan's first ``rest_s``, 0.3 s).
What the sensor reads there is its zero error and its noise. :func:`sensor_zero`
takes the readings before the first motor or valve command, at least
``min_rest_s`` of them, and gives their median, the noise and their number.

The sensor cannot read below 0: it clips there, as a brake pressure sensor's
output does. So a calibrated sensor's noise reads as its upper half only: its
mean, 0.008 MPa for the built-in sensor's 0.02 MPa noise, is the clipping,
not a zero error. The median and the upper quantiles are not touched by that
clipping while the zero is at or above 0, so the zero is the median and the
noise the distance from it to the 84th percentile (one standard deviation of
a normal noise).

A zero below 0 makes more than half the readings 0. Where they are so by
more than ``CLIP_SIGMAS`` binomial standard deviations (``n0 > n/2 + 3
sqrt(n)/2``) and at least ``MIN_ABOVE`` readings lie above 0, the zero and
the noise are the maximum-likelihood fit of a normal to the readings censored
as the sensor makes them (``scipy.stats.norm.fit`` on
``scipy.stats.CensoredData``; the Tobit model, Tobin 1958): a reading of 0 is
a value below half a step of the readings (it rounds to 0, or below it and
clips), one of ``k`` steps a value within half a step of ``k`` steps. The fit
is taken only where the readings are a noise at rest and the fit stands out:

* the readings above 0 come as often in the rest's second half as in its
  first (within three standard deviations: a record that starts while the
  pressure still bleeds off has them all first), and none lies more than five
  fitted standard deviations above the fitted zero (spikes);
* the fitted zero is below 0 by more than three of its own standard errors
  (from the observed information: the log-likelihood's Hessian) and one and a
  half steps. Rounding alone puts a little more than half a calibrated
  sensor's readings at 0 (56 % for the built-in sensor), and this keeps such
  a sensor on its median, as it reads;
* a sensor with readings below 0 does not clip: its median is its zero.

Elsewhere the median and the percentile noise are kept. So a sensor reading
0.03 MPa low with a 0.03 MPa noise is measured; one reading 0.09 MPa low with
a 0.01 MPa noise reads 0 throughout and is not (its zero stays 0).

A controller that knows the zero subtracts it from every reading
(``MotorValveController(sensor_zero_mpa=...)``, docs/model.md §29). Without
it, a sensor that reads 0.06 MPa at rest looks like a pressure above a zero
reference to eq 40's 0.05 MPa band: the valve opens and shuts on noise all the
time the brakes are released, and every held pressure ends 0.06 MPa low.

:attr:`SensorZero.correction_mpa` is the zero where it stands out of the
noise, more than three standard errors of a median (``3 sqrt(pi/2) sd /
sqrt(n)``) from 0, and more than one step of the readings (the smallest
difference between two of them: a median of quantised readings lands on a
step; the test is at one and a half steps), and 0 otherwise, so a calibrated
sensor is left exactly as it reads. A fitted zero below 0 has passed its own
test, on its own standard error, which is wider.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehb.control.split import MAX_ZERO_MPA
from ehb.ident.data import Dataset
from ehb.tomlfile import toml_float as _f

#: the shortest rest that gives a zero (s)
MIN_REST_S = 0.1
#: a median's standard error over a mean's, for normal readings: sqrt(pi / 2)
SE_MEDIAN = math.sqrt(math.pi / 2.0)
#: a median above ``MAX_ZERO_MPA`` is not a zero error: the record starts with pressure in
#: the wheels. A noise above this (MPa) is not a working pressure sensor: eq 40's floor
#: would be 2.5 times it (``ehb.sim.controllers.dead_zone_for``)
MAX_NOISE_MPA = 0.2
#: more readings at 0 than half by this many binomial standard deviations: a zero below 0
CLIP_SIGMAS = 3.0
#: the fewest readings above 0 that a zero below 0 is fitted on
MIN_ABOVE = 10


@dataclass(frozen=True)
class SensorZero:
    """The sensor's reading at rest.

    Attributes
    ----------
    zero_mpa : float
        The zero: the median reading at rest, or, below 0, the censored fit's
        mean (module notes), MPa.
    noise_mpa : float
        The noise: the 84th percentile of the readings less their median, or the
        censored fit's standard deviation, MPa.
    samples : int
        How many readings it is measured on.
    step_mpa : float
        The smallest difference between two readings (the sensor's quantisation
        step; 0: fewer than two values).
    """

    zero_mpa: float
    noise_mpa: float
    samples: int
    step_mpa: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.zero_mpa) and abs(self.zero_mpa) <= MAX_ZERO_MPA):
            raise ValueError(f"sensor zero_mpa must lie in [-{MAX_ZERO_MPA}, {MAX_ZERO_MPA}] "
                             f"MPa, got {self.zero_mpa!r}")
        if not (math.isfinite(self.noise_mpa) and 0.0 <= self.noise_mpa <= MAX_NOISE_MPA):
            raise ValueError(f"sensor noise_mpa must lie in [0, {MAX_NOISE_MPA}] MPa, got "
                             f"{self.noise_mpa!r}")
        if not (math.isfinite(self.step_mpa) and 0.0 <= self.step_mpa <= MAX_ZERO_MPA):
            raise ValueError(f"sensor step_mpa must lie in [0, {MAX_ZERO_MPA}] MPa, got "
                             f"{self.step_mpa!r}")
        if self.samples < 2:
            raise ValueError(f"sensor zero samples must be >= 2, got {self.samples!r}")

    @property
    def correction_mpa(self) -> float:
        """What a controller subtracts from its readings: the zero where it stands out of
        the noise (module notes), else 0."""
        # the standard error of a median of n normal readings: sqrt(pi/2) sd / sqrt(n)
        se = SE_MEDIAN * self.noise_mpa / math.sqrt(self.samples)
        # a median of quantised readings lands on a step: one step is not yet a zero
        # (half a step between: the steps' rounding in the readings)
        if abs(self.zero_mpa) > max(3.0 * se, 1.5 * self.step_mpa):
            return self.zero_mpa
        return 0.0


def sensor_zero(ds: Dataset, min_rest_s: float = MIN_REST_S) -> SensorZero | None:
    """The zero on the readings before the record's first motor or valve command;
    ``None`` when that rest is shorter than ``min_rest_s``, holds a reading that is
    not a number, or reads more than ``MAX_ZERO_MPA`` (pressure in the wheels)."""
    acting = np.flatnonzero((ds.motor_pwm > 0.0) | (ds.valve_pwm > 0.0))
    k = int(acting[0]) if acting.size else ds.pressure.size
    if k < 2 or k * ds.dt_s < min_rest_s - 1e-9:
        return None
    y = ds.pressure[:k]
    if not np.all(np.isfinite(y)):
        return None
    median = float(np.median(y))
    noise = float(np.percentile(y, 84.13) - median)
    if abs(median) > MAX_ZERO_MPA or noise > MAX_NOISE_MPA:
        return None
    values = np.unique(y)
    step = min(float(np.min(np.diff(values))) if values.size > 1 else 0.0, MAX_ZERO_MPA)
    below = _zero_below(y, step)
    if below is not None:
        median, noise = below
    return SensorZero(median, noise, int(k), step)


def _zero_below(y: np.ndarray, step: float) -> tuple[float, float] | None:
    """The zero and the noise of readings ``y`` clipped at 0 more than half the time
    (module notes); ``None`` where that is not so, too few lie above 0, the readings
    above 0 are not a stationary noise, or the fit does not stand out of its own
    standard error (the median and its noise are kept then)."""
    n = y.size
    if np.any(y < 0.0):
        return None                     # a sensor that reads below 0: its median is its zero
    at_zero = y <= 0.0
    n0 = int(np.count_nonzero(at_zero))
    above = y[~at_zero]
    m = above.size
    if n0 <= 0.5 * n + CLIP_SIGMAS * 0.5 * math.sqrt(n) or m < MIN_ABOVE:
        return None
    # noise at rest comes as often in the rest's second half as in its first (the
    # difference of the two counts has a standard deviation of sqrt(m)); a record that
    # starts while pressure still bleeds off has all of it first
    first = int(np.count_nonzero(~at_zero[:n // 2]))
    if abs(2 * first - m) > CLIP_SIGMAS * math.sqrt(m) + 1:
        return None
    from scipy.stats import CensoredData, norm

    steps = above / step if step > 0.0 else None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    cut = 0.0
    if steps is not None and np.allclose(steps, np.round(steps), rtol=0.0, atol=1e-6):
        k = np.round(steps)
        lo, hi, cut = (k - 0.5) * step, (k + 0.5) * step, 0.5 * step
        data = CensoredData(left=np.full(n0, cut), interval=np.column_stack([lo, hi]))
    else:                               # readings not on one grid: taken as they are
        data = CensoredData(uncensored=above, left=np.zeros(n0))
    with np.errstate(divide="ignore"):  # log(0) of far-out cells while the fit searches
        loc, scale = (float(x) for x in norm.fit(data))
    if not (math.isfinite(loc) and math.isfinite(scale) and -MAX_ZERO_MPA <= loc < 0.0
            and 0.0 < scale <= MAX_NOISE_MPA):
        return None
    if above.max() > loc + 5.0 * scale:
        return None                     # a reading that no noise of this size gives
    se = _loc_standard_error(loc, scale, n0, cut, above, lo, hi)
    if not loc < -max(CLIP_SIGMAS * se, 1.5 * step):
        return None                     # inside its own uncertainty: the median stays
    return loc, scale


def _loc_standard_error(loc: float, scale: float, n0: int, cut: float, above: np.ndarray,
                        lo: np.ndarray | None, hi: np.ndarray | None) -> float:
    """The censored fit's standard error of its mean: from the observed information,
    the negative log-likelihood's Hessian in (mean, sd) by central differences."""
    from scipy.stats import norm

    def nll(mu: float, sd: float) -> float:
        ll = n0 * float(norm.logcdf((cut - mu) / sd))
        if lo is not None and hi is not None:
            cells = norm.cdf((hi - mu) / sd) - norm.cdf((lo - mu) / sd)
            ll += float(np.sum(np.log(np.maximum(cells, 1e-300))))
        else:
            ll += float(np.sum(norm.logpdf((above - mu) / sd))) - above.size * math.log(sd)
        return -ll

    h = 1e-3 * scale
    f0 = nll(loc, scale)
    hmm = (nll(loc + h, scale) - 2.0 * f0 + nll(loc - h, scale)) / h ** 2
    hss = (nll(loc, scale + h) - 2.0 * f0 + nll(loc, scale - h)) / h ** 2
    hms = (nll(loc + h, scale + h) - nll(loc + h, scale - h)
           - nll(loc - h, scale + h) + nll(loc - h, scale - h)) / (4.0 * h ** 2)
    det = hmm * hss - hms ** 2
    if not (det > 0.0 and hss > 0.0):
        return math.inf                 # not a maximum: nothing is taken from the fit
    return math.sqrt(hss / det)


def zero_lines(stage: str, z: SensorZero) -> list[str]:
    """The model file's ``[STAGE.sensor_zero]`` table."""
    return ["", f"[{stage}.sensor_zero]",
            "# the pressure sensor at rest before the record's first command; a controller",
            "# subtracts the zero where it stands out of the noise (docs/model.md §29)",
            f"zero_mpa = {_f(z.zero_mpa)}  # median reading at rest (below 0: the "
            "censored fit), MPa",
            f"noise_mpa = {_f(z.noise_mpa)}  # 84th percentile less the median (below 0: "
            "the fit's sd), MPa",
            f"samples = {z.samples}  # readings it is measured on",
            f"step_mpa = {_f(z.step_mpa)}  # the smallest difference of two readings, MPa"]


def read_zero(r: Any) -> SensorZero:
    """``[STAGE.sensor_zero]`` from a model file (``r``: its ``ehb.tomlfile.Reader``)."""
    r.unknown({"zero_mpa", "noise_mpa", "samples", "step_mpa"})
    zero, noise = r.number("zero_mpa"), r.number("noise_mpa")
    if abs(zero) > MAX_ZERO_MPA:
        raise r.fail("zero_mpa", f"must lie in [-{MAX_ZERO_MPA}, {MAX_ZERO_MPA}] MPa (more is "
                                 f"pressure in the wheels, not a zero error), got {zero!r}")
    if not 0.0 <= noise <= MAX_NOISE_MPA:
        raise r.fail("noise_mpa", f"must lie in [0, {MAX_NOISE_MPA}] MPa (more is not a "
                                  f"working sensor), got {noise!r}")
    step = r.number("step_mpa") if "step_mpa" in r.table else 0.0
    if not 0.0 <= step <= MAX_ZERO_MPA:
        raise r.fail("step_mpa", f"must lie in [0, {MAX_ZERO_MPA}] MPa, got {step!r}")
    return SensorZero(zero, noise, r.integer("samples", lo=2), step)
