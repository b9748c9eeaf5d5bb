"""The report's stopping figure: the pedal maneuvers' pressures braking a car (ehb.vehicle).

Each fast-apply run of Figure 16 (without and with brake assist, the vacuum
booster's pressure on the same pedal, and the hydraulic fallback: the same
driver's force on the master cylinder when the unit is off, docs/model.md §22)
brakes the laden mid-size car of ``ehb.vehicle.VehicleParams`` from 100 km/h on
dry asphalt, without ABS; the metrics are timed from the pedal's first movement.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def stopping_figure(runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Stopping from 100 km/h on dry asphalt: each maneuver with and without BA, the VBB
    and the hydraulic fallback (the driver's force on the PFS, eq 19, on the master
    cylinder instead)."""
    from ehb.faults.fallback import fallback_pressure_mpa
    from ehb.pedal.pfs import PFSParams
    from ehb.plot import plt
    from ehb.sim.stopping import DEFAULT_SPEED_KM_H, brake_onset_s
    from ehb.vehicle import VehicleParams, simulate_stop, stopping_metrics

    veh = VehicleParams()
    v0 = DEFAULT_SPEED_KM_H / 3.6
    values: dict[str, Any] = {}
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    styles = {"pedal-fast-apply": "-", "pedal-panic-apply": "--"}
    for name, r in runs.items():
        onset = brake_onset_s(r["no_ba"])
        pedal = r["no_ba"].pedal
        force = PFSParams().force(pedal.travel_true_mm)
        traces = {"VBB": r["vbb"], "EHB": r["no_ba"].pressure, "EHB + BA": r["with_ba"].pressure,
                  "fallback": fallback_pressure_mpa(r["no_ba"].t, force)}
        for label, color in (("VBB", "b"), ("EHB", "g"), ("EHB + BA", "r"),
                             ("fallback", "0.45")):
            run = simulate_stop(r["no_ba"].t, traces[label], v0, veh)
            values[f"{name} {label}"] = stopping_metrics(run, onset)
            x0 = float(np.interp(onset, run.t, run.distance_m))
            a1.plot(run.t - onset, run.speed_m_s * 3.6, color=color, ls=styles[name], lw=1.1,
                    label=f"{label}, {name[6:]}")
            a2.plot(run.t - onset, run.distance_m - x0, color=color, ls=styles[name], lw=1.1)
    a1.set_ylabel("speed (km/h)")
    a1.set_title("Stopping from 100 km/h, dry asphalt, no ABS (ehb.vehicle)")
    a1.legend(fontsize=7, ncol=2)
    a2.set_ylabel("distance since the pedal moved (m)")
    a2.set_xlabel("time since the pedal moved (s)")
    a2.set_xlim(-0.2, None)
    a2.set_ylim(0, None)
    for ax in (a1, a2):
        ax.grid(True, alpha=0.3)
    return {"fig": fig, "values": values}
