"""The model-uncertainty set ``ehb design`` holds its candidates to (docs/design.md).

A :class:`Perturbation` changes both identified stages the way the unit may
differ from its models: the static gains, the pressurising model's slowest
time constant, the delays, the input maps' dead zones. :data:`UNCERTAINTY` is
the stated set: the identified models, each factor alone at both ends, and
two corners; :func:`perturb` applies one member.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ehb.lti import ARXModel
from ehb.maps import InputMap
from ehb.sim.controllers import PlantModels


@dataclass(frozen=True)
class Perturbation:
    """One member of the model-uncertainty set, applied to both identified stages.

    Parameters
    ----------
    name : str
        A short label for tables.
    gain : float
        Factor on both stages' static gains (``b`` scaled), > 0.
    slow_tau : float
        Factor on the time constant of the pressurising model's slowest pole
        (the other poles and the static gain kept), > 0.
    delay : int
        Samples added to both stages' delays (the result at least 0).
    map_shift : float
        PWM added to both input maps' duty axis: the dead zone ends later
        (> 0) or earlier (< 0), as when the identified map is off by that much.
    """

    name: str
    gain: float = 1.0
    slow_tau: float = 1.0
    delay: int = 0
    map_shift: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and self.gain > 0):
            raise ValueError(f"perturbation {self.name}: gain must be > 0, got {self.gain!r}")
        if not (math.isfinite(self.slow_tau) and self.slow_tau > 0):
            raise ValueError(f"perturbation {self.name}: slow_tau must be > 0, "
                             f"got {self.slow_tau!r}")
        if int(self.delay) != self.delay:
            raise ValueError(f"perturbation {self.name}: delay must be whole samples")
        if not (math.isfinite(self.map_shift) and abs(self.map_shift) < 0.5):
            raise ValueError(f"perturbation {self.name}: map_shift must lie in (-0.5, 0.5)")


#: The uncertainty set ``ehb design`` holds its candidates to (docs/design.md):
#: the identified models, each factor alone at both ends, and two corners.
UNCERTAINTY: tuple[Perturbation, ...] = (
    Perturbation("nominal"),
    Perturbation("gain x0.7", gain=0.7),
    Perturbation("gain x1.3", gain=1.3),
    Perturbation("slow pole tau x0.7", slow_tau=0.7),
    Perturbation("slow pole tau x1.3", slow_tau=1.3),
    Perturbation("delay -1", delay=-1),
    Perturbation("delay +1", delay=1),
    Perturbation("map -0.03", map_shift=-0.03),
    Perturbation("map +0.03", map_shift=0.03),
    Perturbation("gain x1.3, delay +1", gain=1.3, delay=1),
    Perturbation("gain x0.7, tau x1.3, delay +1", gain=0.7, slow_tau=1.3, delay=1),
)


def _shift_slow_pole(model: ARXModel, factor: float) -> ARXModel:
    """``model`` with its slowest pole's time constant times ``factor``, same static gain.

    The slowest pole is the one of largest magnitude ``r``; its time constant
    is ``-Ts / ln r``. A complex pair moves together (its angle kept). A model
    whose slowest pole is not inside the unit circle (an integrating pump: no
    finite time constant) is returned as it is.
    """
    if factor == 1.0 or model.na == 0:
        return model
    poles = np.roots(np.concatenate([[1.0], model.a]))
    i = int(np.argmax(np.abs(poles)))
    r = float(np.abs(poles[i]))
    if not 0.0 < r < 1.0:
        return model
    tau = -model.ts_s / math.log(r)
    scale = math.exp(-model.ts_s / (tau * factor)) / r
    moved = np.isclose(np.abs(poles), r, rtol=1e-9, atol=0.0)    # the pole, or the pair
    poles = np.where(moved, poles * scale, poles)
    a = np.real(np.poly(poles))[1:]
    gain_old = model.b.sum() / (1.0 + model.a.sum())
    b = model.b * (gain_old * (1.0 + a.sum()) / model.b.sum())
    return ARXModel(a, b, model.delay_samples, model.ts_s)


def _shift_map(m: InputMap, dv: float) -> InputMap:
    """The map with its dead zone ending ``dv`` later (earlier for ``dv < 0``): the running
    part ``[v0, 1]`` stretched onto ``[v0 + dv, 1]``, so ``f(1) = 1`` still."""
    if dv == 0.0:
        return m
    v, u = np.asarray(m.v, dtype=float), np.asarray(m.u, dtype=float)
    v0 = m.dead_zone_end
    v1 = min(max(v0 + dv, 0.0), 0.95)
    run = v >= v0
    knots = np.concatenate([[0.0], v1 + (v[run] - v0) * (1.0 - v1) / (1.0 - v0)])
    knots[-1] = 1.0                        # exactly, whatever the rounding of the stretch
    vals = np.concatenate([[0.0], u[run]])
    keep = np.concatenate([[True], np.diff(knots) > 1e-12])
    return InputMap(knots[keep], vals[keep], name=m.name)


def perturb(models: PlantModels, p: Perturbation) -> PlantModels:
    """The models of ``p``'s member of the uncertainty set."""
    mm = _shift_slow_pole(models.motor_model, p.slow_tau)
    mm = replace(mm, b=mm.b * p.gain, delay_samples=max(0, mm.delay_samples + p.delay))
    vm = models.valve_model
    vm = replace(vm, b=vm.b * p.gain, delay_samples=max(0, vm.delay_samples + p.delay))
    return PlantModels(mm, _shift_map(models.motor_map, p.map_shift), vm,
                       _shift_map(models.valve_map, p.map_shift), models.motor_output_map)
