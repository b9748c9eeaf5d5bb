"""The identified models as a plant: what ``ehb design`` tunes the GPC pair on.

A user with a model file (``ehb identify DATA --out FILE.toml``) has no
physical model of their unit, only the two identified Hammerstein-ARX stages
(docs/model.md §10-§11). :class:`ModelPlant` puts them together as a plant of
the plant contract (``ehb.plant.contract``), stepped at the pressurising
model's sample time ``Ts`` (10 ms), the way the hardware works (docs/design.md):

* **pump** (the pressurising stage, eq 17 on ``u = f_m(v_m)``): the pressure
  the ARX model predicts from the past pressures and inputs,
  ``y(k+1) = -a1 y(k) - ... + b0 u(k-d) + ...``, but never less than the
  pressure now: the pump only pushes fluid in, and with the motor slowing or
  stopped the check valves hold the pressure (the model identified on steps
  from rest would otherwise let it fall). So a stopped motor holds, and a
  restarted one raises the pressure only once its input exceeds the holding
  input ``y/K``, as on the unit. With the stage's output map ``g``
  (``PlantModels.motor_output_map``, docs/model.md §26) the ARX model runs on
  ``z = g(y)`` and the pressure is ``g^-1`` of its output.
* **valve** (the depressurising stage, eq 18 on ``ln y`` and
  ``u = f_v(v_v)``): every valve sample (``Ts_v``, 20 ms, a whole number of
  pump samples) ``ln y`` moves by the model's increment
  ``-sum a_i ln y(k-i) - ln y(k-1) + sum b_j u(k-1-d-j)`` (``sum b u``
  for eq 18's integrator), only while an input is in its window and only
  downwards: a closed valve holds.
* **sensor**: the measured pressure is ``y`` plus Gaussian noise, quantised,
  clipped at 0 (``noise_mpa``, ``resolution_mpa``: the default plant's
  0.02 MPa and 0.0061 MPa).

:func:`run_surrogate` is the same plant with a packed controller
(``ehb.control.compiled``) in one compiled loop, the loop of ``ehb.sim.simulate``
with a plant tick equal to the controller period: the controller sees ``y0``
at tick 0 and the plant's reading after each step from then on.
``tests/test_design.py`` requires the two to give the same commands.

The model-uncertainty set the design holds its candidates to is in
``ehb.design.uncertainty``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehb.control.compiled import CompiledController
from ehb.control.twins import split_step
from ehb.jit import USE_NUMBA
from ehb.maps import output_params, output_y, output_z
from ehb.plant.contract import PlantReading
from ehb.plant.embed import HAVE_NUMBA
from ehb.sim.controllers import PlantModels

#: the default plant's pressure sensor (``PlantParams().sensor``): noise sigma and step
NOISE_MPA = 0.02
RESOLUTION_MPA = 0.0061
#: ln y is taken of at least this pressure (the valve channel's floor)
LOG_FLOOR_MPA = 0.05


def valve_every(models: PlantModels) -> int:
    """Pump samples per valve sample (``Ts_v / Ts``), a whole number >= 1."""
    ratio = models.valve_model.ts_s / models.motor_model.ts_s
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6:
        raise ValueError(f"the depressurising model's sample time ({models.valve_model.ts_s:g} s) "
                         f"must be a whole multiple of the pressurising one's "
                         f"({models.motor_model.ts_s:g} s): identify both stages on one grid")
    return n


class ModelPlant:
    """The two identified stages as a plant of the plant contract (module notes).

    Parameters
    ----------
    models : PlantModels
        Both stages and both input maps (``ehb.sim.model_file.load_plant_models``).
    noise_mpa, resolution_mpa : float
        The sensor's noise sigma and quantisation step (MPa).
    seed : int
        Seed of the sensor noise; ``reset`` restarts its sequence.
    """

    def __init__(self, models: PlantModels, noise_mpa: float = NOISE_MPA,
                 resolution_mpa: float = RESOLUTION_MPA, seed: int = 0) -> None:
        self.models = models
        self.dt_s = models.motor_model.ts_s
        self.valve_every = valve_every(models)
        self.noise_mpa, self.resolution_mpa, self.seed = noise_mpa, resolution_mpa, seed
        self.reset()

    def reset(self, pressure_mpa: float = 0.0) -> None:
        m = self.models
        self._wa, self._wpsi = output_params(m.motor_output_map)
        self.y = float(pressure_mpa)
        self._yh = [output_z(self._wa, self._wpsi, self.y)] * m.motor_model.na
        self._uh = [0.0] * (m.motor_model.delay_samples + m.motor_model.nb)
        self._xh = [math.log(max(self.y, LOG_FLOOR_MPA))] * m.valve_model.na
        self._vh = [0.0] * (m.valve_model.delay_samples + m.valve_model.nb)
        self._k = 0
        self._rng = np.random.default_rng(self.seed)

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
        m = self.models
        if self._k % self.valve_every == 0:               # a valve sample
            if any(u != 0.0 for u in self._vh):
                self._xh[0] = math.log(max(self.y, LOG_FLOOR_MPA))
                va, vb, dv = m.valve_model.a, m.valve_model.b, m.valve_model.delay_samples
                dx = -sum(float(va[i]) * self._xh[i] for i in range(len(va))) - self._xh[0]
                dx += sum(float(vb[j]) * self._vh[dv + j] for j in range(len(vb)))
                if dx < 0.0:
                    self.y *= math.exp(dx)
                    # the pump stage's past output follows: z = g(y) of the pressure now
                    self._yh[0] = output_z(self._wa, self._wpsi, self.y)
            self._xh = [math.log(max(self.y, LOG_FLOOR_MPA))] + self._xh[:-1]
            self._vh = [float(m.valve_map(valve_pwm))] + self._vh[:-1]
        ma, mb, dm = m.motor_model.a, m.motor_model.b, m.motor_model.delay_samples
        self._uh = [float(m.motor_map(motor_pwm))] + self._uh[:-1]
        wa, wpsi = self._wa, self._wpsi
        # the ARX model runs on z = g(y); _yh holds g of the past pressures
        z = -sum(float(ma[i]) * self._yh[i] for i in range(len(ma)))
        z += sum(float(mb[j]) * self._uh[dm + j] for j in range(len(mb)))
        y = max(output_y(wa, wpsi, z), self.y, 0.0)
        self._yh = [output_z(wa, wpsi, y)] + self._yh[:-1]
        self.y = y
        self._k += 1
        return PlantReading(_measure(y, self.noise_mpa * float(self._rng.standard_normal()),
                                     self.resolution_mpa), y)


def _measure(y: float, noise: float, resolution: float) -> float:  # pragma: no cover - jit
    v = y + noise
    if resolution > 0.0:
        v = round(v / resolution) * resolution
    return max(v, 0.0)


def _interp(xs: Any, ys: Any, x: float) -> float:  # pragma: no cover - jit
    """``np.interp(x, xs, ys)`` for a scalar (held at the ends)."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    j = 0
    while xs[j + 1] < x:
        j += 1
    return (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]) * (x - xs[j]) + ys[j]


def _loop(ma: Any, mb: Any, dm: int, wa: float, wpsi: float, va: Any, vb: Any, dvv: int,
          ve: int, mv: Any, mu: Any, vv: Any, vu: Any, y0: float, ref: Any, w: Any,
          noise: float, resolution: float,
          sf: Any, ss: Any, mcf: Any, mcs: Any, mh: Any, mm: Any, mtt: Any,
          vcf: Any, vcs: Any, vh: Any, vm: Any, vtt: Any,
          mul: Any, mvl: Any, vul: Any, vvl: Any,
          y_out: Any, vm_out: Any, vv_out: Any) -> None:  # pragma: no cover - jit
    """:class:`ModelPlant` under ``split_step``, one controller step per plant step."""
    n = ref.shape[0]
    na, nb, nva, nvb = ma.shape[0], mb.shape[0], va.shape[0], vb.shape[0]
    yh = np.empty(na)
    uh = np.zeros(dm + nb)
    xh = np.empty(nva)
    uvh = np.zeros(dvv + nvb)
    y = y0
    for i in range(na):
        yh[i] = output_z(wa, wpsi, y0)
    for i in range(nva):
        xh[i] = math.log(max(y0, LOG_FLOOR_MPA))
    meas = y0
    for k in range(n):
        vmot, vval = split_step(sf, ss, mcf, mcs, mh, mm, mtt, vcf, vcs, vh, vm, vtt,
                                mul, mvl, vul, vvl, ref[k], meas)
        y_out[k] = y
        vm_out[k] = vmot
        vv_out[k] = vval
        # the plant's step (ModelPlant.step)
        if k % ve == 0:
            active = False
            for i in range(uvh.shape[0]):
                if uvh[i] != 0.0:
                    active = True
            if active:
                xh[0] = math.log(max(y, LOG_FLOOR_MPA))
                dx = 0.0
                for i in range(nva):
                    dx -= va[i] * xh[i]
                dx -= xh[0]
                for j in range(nvb):
                    dx += vb[j] * uvh[dvv + j]
                if dx < 0.0:
                    y *= math.exp(dx)
                    yh[0] = output_z(wa, wpsi, y)      # z = g(y) of the pressure now
            for i in range(nva - 1, 0, -1):
                xh[i] = xh[i - 1]
            xh[0] = math.log(max(y, LOG_FLOOR_MPA))
            for i in range(uvh.shape[0] - 1, 0, -1):
                uvh[i] = uvh[i - 1]
            uvh[0] = _interp(vv, vu, vval)
        for i in range(uh.shape[0] - 1, 0, -1):
            uh[i] = uh[i - 1]
        uh[0] = _interp(mv, mu, vmot)
        zn = 0.0                               # the model's output z = g(y)
        for i in range(na):
            zn -= ma[i] * yh[i]
        for j in range(nb):
            zn += mb[j] * uh[dm + j]
        yn = max(output_y(wa, wpsi, zn), y, 0.0)
        for i in range(na - 1, 0, -1):
            yh[i] = yh[i - 1]
        yh[0] = output_z(wa, wpsi, yn)
        y = yn
        meas = _measure(y, noise * w[k], resolution)


_loop_fn: Any
if HAVE_NUMBA and USE_NUMBA:
    import numba

    from ehb.jit import njit_cached

    _measure = numba.njit(cache=True)(_measure)
    _interp = numba.njit(cache=True)(_interp)
    # the controller's twins are compiled into the loop: its cache goes when they change
    _loop_fn = njit_cached(_loop, depends=("ehb.control.compiled", "ehb.control.twins", "ehb.maps",
                                           "ehb.control.qp", "ehb.jit", "ehb.control.gpc"),
                          nogil=True)
else:  # pragma: no cover - without numba the same code runs as Python
    _loop_fn = _loop


@dataclass(frozen=True)
class SurrogateArrays:
    """A :class:`PlantModels` as the compiled loop's arrays."""

    ma: np.ndarray
    mb: np.ndarray
    dm: int
    wa: float          # the output map's a (0: none) and psi (MPa)
    wpsi: float
    va: np.ndarray
    vb: np.ndarray
    dv: int
    ve: int
    mv: np.ndarray
    mu: np.ndarray
    vv: np.ndarray
    vu: np.ndarray
    ts: float

    @classmethod
    def of(cls, models: PlantModels) -> SurrogateArrays:
        f = np.ascontiguousarray
        mm, vm = models.motor_model, models.valve_model
        wa, wpsi = output_params(models.motor_output_map)
        return cls(f(mm.a, dtype=float), f(mm.b, dtype=float), mm.delay_samples, wa, wpsi,
                   f(vm.a, dtype=float), f(vm.b, dtype=float), vm.delay_samples,
                   valve_every(models),
                   f(models.motor_map.v, dtype=float), f(models.motor_map.u, dtype=float),
                   f(models.valve_map.v, dtype=float), f(models.valve_map.u, dtype=float),
                   mm.ts_s)


@dataclass(frozen=True)
class SurrogateRun:
    """One run on the surrogate: per controller step, the true pressure before the
    step and the applied duties (``y[k]``, ``motor_pwm[k]``, ``valve_pwm[k]``)."""

    y: np.ndarray
    motor_pwm: np.ndarray
    valve_pwm: np.ndarray


def run_surrogate(cc: CompiledController, plant: SurrogateArrays, ref: np.ndarray,
                  y0: float, w: np.ndarray, noise_mpa: float = NOISE_MPA,
                  resolution_mpa: float = RESOLUTION_MPA) -> SurrogateRun:
    """Run the packed controller ``cc`` on the surrogate ``plant`` through ``ref``.

    ``ref`` is the reference at each controller step (MPa), ``w`` standard
    normal draws (at least ``len(ref)``) for the sensor noise, ``y0`` the
    pressure at rest at the start.
    """
    n = ref.shape[0]
    if w.shape[0] < n:
        raise ValueError(f"w has {w.shape[0]} draws; the run needs {n}")
    ss, mcs, mh, vcs, vh = cc.state()
    y = np.empty(n)
    um = np.empty(n)
    uv = np.empty(n)
    p = plant
    _loop_fn(p.ma, p.mb, p.dm, p.wa, p.wpsi, p.va, p.vb, p.dv, p.ve, p.mv, p.mu, p.vv, p.vu,
             float(y0),
             np.ascontiguousarray(ref, dtype=float), w, float(noise_mpa), float(resolution_mpa),
             cc.sf, ss, cc.motor_cf, mcs, mh, cc.motor_m, cc.motor_tt,
             cc.valve_cf, vcs, vh, cc.valve_m, cc.valve_tt,
             cc.motor_ul, cc.motor_vl, cc.valve_ul, cc.valve_vl, y, um, uv)
    return SurrogateRun(y, um, uv)


def full_input_t90(plant: SurrogateArrays, target_mpa: float, horizon_s: float = 5.0
                   ) -> float:
    """The surrogate's 90 % time of ``target_mpa`` under full motor input from rest.

    The model's own limit: no controller rises faster on it. ``inf`` if the
    full input never gets there within ``horizon_s``.
    """
    ts_s = plant.ts
    n = int(round(horizon_s / ts_s))
    u1 = float(np.interp(1.0, plant.mv, plant.mu))
    uh = np.zeros(plant.dm + plant.mb.size)
    yh = np.zeros(plant.ma.size)
    y = 0.0
    wa, wpsi = plant.wa, plant.wpsi
    for k in range(n):
        uh = np.roll(uh, 1)
        uh[0] = u1
        zn = -float(plant.ma @ yh) + float(plant.mb @ uh[plant.dm:])
        y = max(output_y(wa, wpsi, zn), y, 0.0)
        yh = np.roll(yh, 1)
        yh[0] = output_z(wa, wpsi, y)
        if y >= 0.9 * target_mpa:
            return (k + 1) * ts_s
    return math.inf
