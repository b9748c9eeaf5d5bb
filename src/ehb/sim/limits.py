"""The physical limit a pressure controller is measured against.

``time_optimal_t90`` is the rise time no controller can beat on a given plant:
the motor at full PWM from rest, the valve closed. ``ehb simulate`` reports it
next to the metrics of an 8 MPa step, and Figure 22's check compares the GPC
with it.
"""

from __future__ import annotations

from ehb.params import PlantParams
from ehb.plant.model import Plant


class UnreachableTarget(RuntimeError):
    """Full motor PWM does not bring the plant to 90 % of the target: no t90 exists."""


def time_optimal_t90(params: PlantParams, target_mpa: float) -> float:
    """t90 of the physical limit: full motor PWM from rest until ``target_mpa``.

    The plant is stepped at 1 ms with the motor at PWM 1 until the true pressure
    first reaches 90 % of the target (what it does after that does not matter).
    Raises ``UnreachableTarget`` when it does not within 10 s.
    """
    plant = Plant(params)
    t, level = 0.0, 0.9 * target_mpa
    while plant.pressure_mpa < level:
        plant.advance(1.0, 0.0, 1)
        t += plant.dt_s
        if t > 10.0:
            raise UnreachableTarget(f"full motor PWM does not reach {level:g} MPa (90 % of "
                                    f"the target) within 10 s on this parameter set")
    return t
