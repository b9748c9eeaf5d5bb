"""The paper's controller simulations (Figures 18-23), regenerated on our plant.

Each figure is a function ``figNN(params, out, quick)`` that runs the
experiment, writes its PNG(s) into ``out`` and returns an :class:`Experiment`:
the measured numbers and the paper's claims, each claim judged from the run.

* Figures 18/19: 8 MPa step, Nu = 1, Np in {1, 5, 10, 20, 30}: pressure and
  motor PWM (valve 6 kept out, as in a pressurising-only simulation).
* Figure 20: the same step, Np = 8, Nu in {1, 2, 3, 4}.
* Figure 21: release from 8 MPa to 2 MPa, motor stopped, Nu = 1, several Np.
* Figures 22/23: the tracking profile, GPC and PID with and without the dead
  zone; plus the time-optimal check of the default GPC on the 8 MPa step.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ehb.control.gpc import GPCSettings
from ehb.control.split import MotorValveController
from ehb.control.supervisor import ErrorDeadZone
from ehb.experiments.claims import Claim, Experiment
from ehb.params import PlantParams
from ehb.results import SimResult
from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC, gpc, make_controller
from ehb.sim.limits import time_optimal_t90
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import Maneuver, make_maneuver
from ehb.sim.metrics import compute_metrics

#: the valve is kept out of pressurising-only runs: it may act only if the
#: pressure exceeds the reference by half of it
MOTOR_ONLY = ErrorDeadZone(km=0.0, kv=0.5)


def _metrics(r: SimResult, m: Maneuver) -> dict[str, Any]:
    return compute_metrics(r, m).to_dict()


def _plot_family(runs: list[tuple[str, SimResult]], title: str, path: Path,
                 show_valve: bool = False) -> str:
    from ehb.plot import plt, save

    n = 3 if show_valve else 2
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.6 * n + 1), sharex=True,
                             gridspec_kw={"height_ratios": [2.2] + [1] * (n - 1)})
    ax_p, ax_m = axes[0], axes[1]
    ax_p.plot(runs[0][1].t, runs[0][1].pressure_ref, "k--", lw=1.2, label="reference")
    for label, r in runs:
        ax_p.plot(r.t, r.pressure, lw=1.3, label=label)
        ax_m.plot(r.t, r.motor_pwm, lw=1.0, label=label)
        if show_valve:
            axes[2].plot(r.t, r.valve_pwm, lw=1.0, label=label)
    ax_p.set_ylabel("pressure (MPa)")
    ax_m.set_ylabel("motor PWM (-)")
    if show_valve:
        axes[2].set_ylabel("valve PWM (-)")
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    ax_p.legend(fontsize=8, loc="best")
    ax_p.set_title(title)
    fig.tight_layout()
    return save(fig, path).name


def _gpc_run(params: PlantParams, m: Maneuver, motor: GPCSettings,
             valve: GPCSettings | None = None,
             supervisor: ErrorDeadZone | None = None) -> SimResult:
    ctl: MotorValveController = gpc(params, motor=motor, valve=valve)
    if supervisor is not None:
        ctl.supervisor = supervisor
    return simulate(m, ctl, params)


def fig18(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 18 and 19: pressurising response and motor output for several Np."""
    exp = Experiment("18", "8 MPa pressurising step for several Np (Nu = 1)")
    m = make_maneuver("step", duration_s=0.8 if quick else 1.5)
    nps = [1, 5, 10, 20, 30]
    runs, rows = [], {}
    for Np in nps:
        r = _gpc_run(params, m, replace(MOTOR_GPC, Np=Np, Nu=1, gamma=0.01), supervisor=MOTOR_ONLY)
        runs.append((f"Np = {Np}", r))
        rows[str(Np)] = _metrics(r, m)
    exp.files.append(_plot_family(runs, "Figure 18: pressurising response at different Np "
                                  "(Nu = 1)", out / "fig18.png"))
    exp.files.append(_plot_family(runs, "Figure 19: controller outputs at different Np",
                                  out / "fig19.png"))
    exp.values["by_np"] = rows
    os_ = [rows[str(n)]["overshoot_mpa"] for n in nps]
    t90 = [rows[str(n)]["t90_s"] for n in nps]
    exp.claims += [
        Claim("Np = 1 overshoots clearly", "about 2 MPa", os_[0], os_[0] >= 1.0),
        Claim("overshoot falls as Np grows", "monotone in Np", os_,
              all(b <= a + 0.02 for a, b in zip(os_, os_[1:], strict=False))),
        Claim("Np >= 20: negligible overshoot", "negligible", os_[3:],
              all(o < 0.02 * 8.0 for o in os_[3:])),
        Claim("Np >= 20 rises slower than Np = 10", "slower", t90,
              min(t90[3:]) > t90[2]),
    ]
    return exp


def fig20(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figure 20: the same step for several Nu at Np = 8."""
    exp = Experiment("20", "8 MPa pressurising step for several Nu (Np = 8)")
    m = make_maneuver("step", duration_s=0.8 if quick else 1.5)
    nus = [1, 2, 3, 4]
    runs, rows = [], {}
    for Nu in nus:
        r = _gpc_run(params, m, replace(MOTOR_GPC, Np=8, Nu=Nu), supervisor=MOTOR_ONLY)
        runs.append((f"Nu = {Nu}", r))
        met = _metrics(r, m)
        # control activity: total variation of the motor PWM after the rise
        k = r.t > (m.step_time_s or 0.0) + 0.15
        met["motor_pwm_variation"] = float(np.sum(np.abs(np.diff(r.motor_pwm[k]))))
        rows[str(Nu)] = met
    exp.files.append(_plot_family(runs, "Figure 20: pressurising response at different Nu "
                                  "(Np = 8)", out / "fig20.png"))
    exp.values["by_nu"] = rows
    os_ = [rows[str(n)]["overshoot_mpa"] for n in nus]
    exp.claims.append(Claim("larger Nu: more flexible but less stable", "Nu = 1 most stable",
                            os_, os_[-1] >= os_[0] and os_[1] >= os_[0]))
    return exp


def fig21(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figure 21: depressurising from 8 MPa with the motor stopped, several Np."""
    exp = Experiment("21", "release from 8 MPa to 2 MPa, motor stopped, several Np (Nu = 1)")
    dur = 1.0 if quick else 1.5
    m = Maneuver("release", np.array([0.0, 0.1, 0.1]), np.array([8.0, 8.0, 2.0]), dur,
                 "8 -> 2 MPa release", initial_pressure_mpa=8.0)
    nps = [1, 2, 3, 5, 10]
    runs, rows = [], {}
    never_motor = ErrorDeadZone(km=0.5, kv=0.0)          # the motor stays stopped
    for Np in nps:
        r = _gpc_run(params, m, MOTOR_GPC, valve=replace(VALVE_GPC, Np=Np, Nu=1),
                     supervisor=never_motor)
        runs.append((f"Np = {Np}", r))
        met = _metrics(r, m)
        # time to 90 % of the fall (to 2.6 MPa) from the step
        k = int(np.argmax(r.pressure <= 8.0 - 0.9 * 6.0))
        met["t90_fall_s"] = float(r.t[k] - 0.1) if r.pressure[k] <= 2.6 else None
        rows[str(Np)] = met
    exp.files.append(_plot_family(runs, "Figure 21: depressurising response at different Np",
                                  out / "fig21.png", show_valve=True))
    exp.values["by_np"] = rows
    t = {n: rows[str(n)]["t90_fall_s"] for n in nps}
    sw = {n: rows[str(n)]["valve_switches"] for n in nps}
    fastest = min((n for n in nps if t[n] is not None), key=lambda n: t[n])
    exp.values["fastest_np"] = fastest
    exp.claims += [
        Claim("Np close to the delay is the fastest", "Np near the delay (d = 1 here)",
              fastest, fastest <= 3),
        Claim("larger Np: slower", "slower", [t[n] for n in nps],
              t[10] is not None and t[10] > t[fastest]),
        Claim("larger Np: more on-off operation", "more on-off", [sw[n] for n in nps],
              sw[10] >= sw[fastest]),
    ]
    return exp


def fig22(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 22 and 23: four methods on the tracking profile; and the limit check."""
    exp = Experiment("22", "tracking profile: GPC and PID, each with and without the dead zone")
    m = make_maneuver("track", duration_s=5.0 if quick else None)
    names = ["gpc-dz", "gpc", "pid-dz", "pid"]
    runs, rows = [], {}
    for name in names:
        r = simulate(m, make_controller(name, params), params)
        runs.append((name, r))
        rows[name] = _metrics(r, m)
    exp.files.append(_plot_family(runs, "Figure 22: tracking performance of four methods",
                                  out / "fig22.png"))
    exp.files.append(_plot_family(runs, "Figure 23: outputs of the four controllers",
                                  out / "fig23.png", show_valve=True))
    exp.values["by_controller"] = rows

    def starts(n: str) -> int:
        return int(rows[n]["motor_starts"] + rows[n]["valve_switches"])

    g, gp, pd, pp = (rows[n] for n in names)
    exp.claims += [
        Claim("GPC-DZ: fewer actuator starts than both PIDs", "fewer start-stops",
              {n: starts(n) for n in names}, starts("gpc-dz") < min(starts("pid-dz"),
                                                                     starts("pid"))),
        Claim("GPC-DZ: less overshoot than both PIDs", "lower overshoot",
              {n: rows[n]["overshoot_mpa"] for n in names},
              g["overshoot_mpa"] < min(pd["overshoot_mpa"], pp["overshoot_mpa"])),
        Claim("without the dead zone the GPC runs the motor far longer",
              "motor driven constantly", {"gpc": gp["motor_on_time_s"],
                                          "gpc-dz": g["motor_on_time_s"]},
              gp["motor_on_time_s"] > 2.0 * g["motor_on_time_s"]),
    ]
    # the physical limit: the default GPC on the 8 MPa step
    step = make_maneuver("step", duration_s=1.0 if quick else 2.0)
    r = simulate(step, make_controller("gpc-dz", params), params)
    met = compute_metrics(r, step)
    t_opt = time_optimal_t90(params, 8.0)
    exp.values["step_gpc_dz"] = met.to_dict()
    exp.values["t90_optimal_s"] = t_opt
    ratio = (met.t90_s or float("inf")) / t_opt
    exp.claims.append(Claim("GPC t90 within 15 % of the time-optimal, overshoot < 2 %",
                            "close to the physical limit (our target)",
                            {"t90_s": met.t90_s, "t90_optimal_s": t_opt, "ratio": ratio,
                             "overshoot_pct": met.overshoot_pct},
                            ratio <= 1.15 and (met.overshoot_pct or 0.0) < 2.0))
    return exp


FIGURES = {"18": fig18, "20": fig20, "21": fig21, "22": fig22}
#: figures produced together with another one
ALIASES = {"19": "18", "23": "22"}
