"""Bring your own plant: ehb identifies it, builds a GPC on it and closes the loop.

The plant below is written from scratch; it is not ``ehb.plant.Plant``. All ehb
asks of it is the plant contract (``ehb.plant.PlantLike``): a tick ``dt_s``,
``reset(pressure_mpa)`` and ``step(motor_pwm, valve_pwm)`` returning what its
sensor reads. Then, as on a real test bench:

1. ``run_bench(plant=...)`` runs the paper's open-loop experiment plan on it
   (motor steps, valve steps, valve PRBS) and records the sensor at 1 kHz;
2. ``identify_pressurize`` / ``identify_depressurize`` fit the Hammerstein-ARX
   pressurising model (eq 17 style) and the log release model (eq 18 style),
   with their input maps;
3. ``gpc_from_models`` builds the constrained GPC pair on those models, behind
   the eq-40 dead zone;
4. ``simulate(..., plant=...)`` runs it on a fresh copy of the plant (another
   noise seed) through an 8 MPa step and the tracking profile.

Run: ``python examples/user_plant.py`` (a few seconds).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ehb.ident.bench import run_bench
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.plant import PlantLike, PlantReading
from ehb.sim import compute_metrics, make_maneuver, simulate
from ehb.sim.controllers import PlantModels, gpc_from_models


class PumpOrificePlant:
    """A first-order-plus-dead-time pump and an orifice, with its own noisy sensor.

    Pressures in MPa, times in s. Both commands reach the hydraulics after
    ``delay_s``. The pump starts above the motor PWM ``um0`` (a dead zone) and
    drives the pressure toward ``p_max * u``, ``u = (um - um0)/(1 - um0)``, with
    time constant ``tau_s``; its check valve cannot pull the pressure down. The
    orifice releases ``d ln p/dt = -rate * uv**0.7`` (and a small ``leak``). The
    sensor adds Gaussian noise of ``noise_mpa`` and rounds to 5 kPa.
    """

    dt_s = 1e-3

    def __init__(self, seed: int = 0, p_max: float = 20.0, um0: float = 0.15,
                 tau_s: float = 0.12, delay_s: float = 0.02, rate: float = 4.0,
                 leak: float = 0.002, noise_mpa: float = 0.01) -> None:
        self.seed, self.p_max, self.um0, self.tau_s = seed, p_max, um0, tau_s
        self.rate, self.leak, self.noise = rate, leak, noise_mpa
        self.n_delay = round(delay_s / self.dt_s)
        self.reset()

    def reset(self, pressure_mpa: float = 0.0) -> None:
        self.p = pressure_mpa
        self.pending = deque([(0.0, 0.0)] * self.n_delay)
        self.rng = np.random.default_rng(self.seed)       # the same noise after every reset

    def step(self, motor_pwm: float, valve_pwm: float) -> PlantReading:
        self.pending.append((motor_pwm, valve_pwm))
        um, uv = self.pending.popleft()
        u = max(0.0, (um - self.um0) / (1.0 - self.um0))
        pump = max(0.0, self.p_max * u - self.p) / self.tau_s
        release = (self.rate * uv ** 0.7 + self.leak) * self.p
        self.p = max(0.0, self.p + self.dt_s * (pump - release))
        reading = round((self.p + self.noise * self.rng.standard_normal()) / 0.005) * 0.005
        return PlantReading(pressure_mpa=max(0.0, reading), pressure_true_mpa=self.p)


def main() -> None:
    bench_plant = PumpOrificePlant(seed=1)
    assert isinstance(bench_plant, PlantLike)
    ds = run_bench(plant=bench_plant)                              # 1. the experiments
    press, rel = identify_pressurize(ds), identify_depressurize(ds)   # 2. the models
    print(f"pressurising model: delay {press.model.delay_samples} x 10 ms, "
          f"fit {press.fit_percent:.1f} %; release model: b = {rel.model.b[0]:.4f}, "
          f"delay {rel.model.delay_samples} x 20 ms, fit {rel.fit_percent:.1f} %")
    controller = gpc_from_models(PlantModels.from_stages(press, rel), dead_zone=True)  # 3.
    for name in ("step", "track"):                                 # 4. the closed loop
        maneuver = make_maneuver(name)
        result = simulate(maneuver, controller, plant=PumpOrificePlant(seed=2))
        m = compute_metrics(result, maneuver)
        overshoot = m.overshoot_pct if m.overshoot_pct is not None else 0.0
        print(f"{name}: overshoot {overshoot:.2f} %, RMS error {m.rms_error_mpa:.3f} MPa")


if __name__ == "__main__":
    main()
