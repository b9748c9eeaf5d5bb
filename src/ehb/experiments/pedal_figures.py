"""The paper's pedal figures (10-16, 24-27), regenerated on our models.

* 10, 11: F-D and P-D curves of the vacuum booster and the PFS / EHB.
* 13, 14, 15: raw, Kalman-filtered and Levant-filtered travel and speed on a
  noisy fast apply with a known true speed; the LD speed against the 10 mm/s
  brake-assist threshold.
* 16: wheel pressure in a fast apply: vacuum booster, EHB without and with BA.
* 24-27: slow pedal apply and release with the PID and with GPC + dead zone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ehb.experiments.claims import Claim, Experiment
from ehb.experiments.stopping import stopping_figure
from ehb.params import PlantParams
from ehb.pedal.assist import BrakeAssist
from ehb.pedal.chain import pedal_chain
from ehb.pedal.filters import KalmanFilter2, LevantDifferentiator, run_filter, tune_kalman
from ehb.pedal.pfs import fit_springs, vbb_force_data, vbb_pressure, vbb_pressure_data
from ehb.pedal.profiles import PEDAL_MANEUVERS
from ehb.pedal.reference import GaussianMap
from ehb.results import SimResult
from ehb.sim.controllers import make_controller
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import Maneuver, make_maneuver
from ehb.sim.metrics import compute_metrics


def _save(fig: Any, out: Path, name: str) -> str:
    from ehb.plot import save

    return save(fig, out / name).name


def fig10(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 10 and 11: pedal force and pressure against travel."""
    from ehb.plot import plt

    exp = Experiment("10", "F-D curves of the vacuum booster and the PFS; P-D curves")
    d, f = vbb_force_data()
    pfs, slopes = fit_springs(d, f)
    f_pfs = pfs.force(d)
    m = d > 0.5
    rms = float(np.sqrt(np.mean((f_pfs[m] - f[m]) ** 2)))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(d, f, ".", color="0.4", ms=4, label="VBB test data (depressing)")
    ax.plot(d, f_pfs, "r-", lw=1.6, label="PFS design (eq 19-20)")
    ax.plot(d, pfs.force(d, with_friction=True), "b--", lw=1.0, label="PFS with rig friction")
    ax.set_xlabel("master-cylinder travel dmc (mm)")
    ax.set_ylabel("pedal force (N)")
    ax.set_title("Figure 10: F-D curve of a VBB and the designed PFS")
    ax.grid(True, alpha=0.3)
    ax.legend()
    exp.files.append(_save(fig, out, "fig10.png"))

    # Figure 11: P-D of the VBB (slow and fast) and of the EHB on our plant
    ds, ps = vbb_pressure_data(fast=False)
    df, pf = vbb_pressure_data(fast=True)
    runs = {}
    for name in ("pedal-slow-apply", "pedal-fast-apply"):
        r = simulate(make_maneuver(name), make_controller("gpc-dz", params), params)
        runs[name] = r
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(ds, ps, "k.", ms=4, label="VBB, slow depression")
    ax.plot(df, pf, "gx", ms=4, label="VBB, fast depression")
    grid = np.linspace(0, 18, 200)
    ax.plot(grid, GaussianMap()(grid), "r-", lw=1.2, label="eq 22 fit (EHB reference)")
    for name, r in runs.items():
        assert r.pedal is not None
        ax.plot(r.pedal.travel_true_mm, r.pressure, lw=1.0, label=f"EHB, {name[6:]}")
    ax.set_xlabel("master-cylinder travel dmc (mm)")
    ax.set_ylabel("pressure (MPa)")
    ax.set_title("Figure 11: P-D curves of the VBB and the EHB")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    exp.files.append(_save(fig, out, "fig11.png"))
    vbb_gap = float(np.max(np.abs(np.interp(df, ds, ps) - pf)))
    slow = runs["pedal-slow-apply"]
    assert slow.pedal is not None
    ehb_rms = float(np.sqrt(np.mean((slow.pressure - GaussianMap()(slow.pedal.travel_true_mm))
                                    ** 2)))
    exp.values.update({"springs_n_per_mm": {"ka": pfs.ka, "kb": pfs.kb, "kc": pfs.kc},
                       "preload_n": pfs.preload_n, "vbb_slopes_n_per_mm": slopes.tolist(),
                       "pfs_fit_rms_n": rms, "vbb_slow_fast_max_gap_mpa": vbb_gap,
                       "ehb_pd_rms_mpa": ehb_rms})
    exp.claims += [
        Claim("PFS curve follows the VBB F-D curve", "similar pedal feel", rms, rms < 8.0),
        Claim("VBB P-D: slow and fast depression almost identical", "almost identical",
              vbb_gap, vbb_gap < 0.5),
        Claim("EHB P-D follows the reference map on a slow apply", "customisable P-D",
              ehb_rms, ehb_rms < 0.5),
    ]
    return exp


def _tune_kalman_travel(raw: np.ndarray, true_travel: np.ndarray, dt_s: float,
                        r: float) -> float:
    """The ``q`` of the KF as a travel filter: least RMS travel error on a training record."""
    grid = np.logspace(1, 7, 49)
    errs = [float(np.sqrt(np.mean((run_filter(KalmanFilter2(dt_s, float(q), r), raw)[0]
                                   - true_travel) ** 2))) for q in grid]
    return float(grid[int(np.argmin(errs))])


def _speed_lag(t: np.ndarray, true_v: np.ndarray, est_v: np.ndarray) -> float:
    """Delay of the estimate's rise through half the peak speed, after the truth."""
    half = 0.5 * float(np.max(true_v))
    i_true = int(np.argmax(true_v >= half))
    i_est = int(np.argmax(est_v >= half))
    return float(t[i_est] - t[i_true])


def fig13(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 13-15: Kalman filter against the Levant differentiator."""
    from ehb.plot import plt

    exp = Experiment("13", "travel and speed: raw, Kalman filter and Levant differentiator")
    s = params.sensor
    dt = params.solver.plant_dt_s
    every = round(1.0 / s.pedal_rate_hz / dt)
    prof, dur, _ = PEDAL_MANEUVERS["pedal-fast-apply"]
    t = np.arange(round(dur / dt) + 1) * dt
    sig = pedal_chain(prof, t, s, dt, seed=0)
    ts = t[::every]
    raw = sig.travel_raw_mm[::every]
    true_d = sig.travel_true_mm[::every]
    true_v = sig.speed_true_mm_s[::every]
    # Kalman: q tuned on another record (the fast release, another seed)
    rprof, rdur, _ = PEDAL_MANEUVERS["pedal-fast-release"]
    tr = np.arange(round(rdur / dt) + 1) * dt
    train = pedal_chain(rprof, tr, s, dt, seed=7)
    r_var = s.pedal_resolution_mm ** 2 / 12 + s.pedal_noise_mm ** 2
    q = tune_kalman(train.travel_raw_mm[::every], train.speed_true_mm_s[::every],
                    1.0 / s.pedal_rate_hz, r_var)
    kf_d, kf_v = run_filter(KalmanFilter2(1.0 / s.pedal_rate_hz, q, r_var), raw)
    # the paper's protocol (Figure 14b): a KF tuned as a travel filter (least travel
    # error, on the same training record), its filtered travel differenced at 100 Hz
    q_travel = _tune_kalman_travel(train.travel_raw_mm[::every], train.travel_true_mm[::every],
                                   1.0 / s.pedal_rate_hz, r_var)
    kft_d, _ = run_filter(KalmanFilter2(1.0 / s.pedal_rate_hz, q_travel, r_var), raw)
    kft_v = np.concatenate([[0.0], np.diff(kft_d) * s.pedal_rate_hz])
    ld = LevantDifferentiator()
    ld_d, ld_v = run_filter(ld, raw)
    raw_v = np.concatenate([[0.0], np.diff(raw) * s.pedal_rate_hz])
    win = (ts >= 0.6) & (ts <= 1.3)

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean((a[win] - true_v[win]) ** 2)))

    rms_ld, rms_kf, rms_kft = rms(ld_v), rms(kf_v), rms(kft_v)
    lag_ld, lag_kf = _speed_lag(ts, true_v, ld_v), _speed_lag(ts, true_v, kf_v)
    lag_kft = _speed_lag(ts, true_v, kft_v)
    # the Figure 14 panels' noise: speed error while the pedal is held (before 0.7 s)
    still = ts < (sig.pedal_start_s or 0.0)
    noise_ld = float(np.sqrt(np.mean(ld_v[still] ** 2)))
    noise_kft = float(np.sqrt(np.mean(kft_v[still] ** 2)))
    peak_kft = float(np.max(np.abs(kft_v[still])))
    vals: dict[str, float | None] = {
            "kalman_q": q, "speed_rms_raw": rms(raw_v), "speed_rms_kf": rms_kf,
            "speed_rms_ld": rms_ld, "lag_kf_s": lag_kf, "lag_ld_s": lag_ld,
            "kalman_travel_q": q_travel, "speed_rms_kf_diff": rms_kft, "lag_kf_diff_s": lag_kft,
            "speed_noise_held_ld": noise_ld, "speed_noise_held_kf_diff": noise_kft,
            "speed_noise_peak_kf_diff": peak_kft,
            "travel_rms_kf": float(np.sqrt(np.mean((kf_d - true_d)[win] ** 2))),
            "travel_rms_ld": float(np.sqrt(np.mean((ld_d - true_d)[win] ** 2))),
            "levant_admissible_C": ld.settings.admissible_C()}
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(ts, raw, color="0.6", lw=0.8, label="raw (100 Hz, 0.1 mm)")
    a1.plot(ts, kft_d, "b", lw=1.0, label="Kalman filter (travel-tuned)")
    a1.plot(ts, ld_d, "r", lw=1.0, label="Levant differentiator")
    a1.plot(ts, true_d, "k--", lw=0.8, label="true travel")
    a1.set_ylabel("travel (mm)")
    a1.legend(fontsize=8)
    a1.set_title("Figure 13: filter performances of the KF and LD")
    a2.plot(ts, ld_d - true_d, "r", lw=0.8, label="LD error")
    a2.plot(ts, kft_d - true_d, "b", lw=0.8, label="KF error")
    a2.set_ylabel("travel error (mm)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=8)
    for ax in (a1, a2):
        ax.grid(True, alpha=0.3)
    exp.files.append(_save(fig, out, "fig13.png"))
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for ax, v, title in zip(axes, (raw_v, kft_v, ld_v, kf_v),
                            ("(a) raw difference", "(b) KF-filtered travel, differenced "
                             "(the paper's)", "(c) Levant differentiator",
                             "(ours) KF velocity state, tuned for speed"), strict=True):
        ax.plot(ts, v, lw=0.9, label=title)
        ax.plot(ts, true_v, "k--", lw=0.8, label="true speed")
        ax.set_ylabel("speed (mm/s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_title("Figure 14: differential outputs of the three methods")
    axes[-1].set_xlabel("time (s)")
    exp.files.append(_save(fig, out, "fig14.png"))
    # Figure 15: the LD speed against the BA threshold
    start = sig.pedal_start_s or 0.0
    cross = ts[np.flatnonzero((ts >= start) & (ld_v > 10.0))]
    t_cross = float(cross[0]) if cross.size else None
    fig, ax = plt.subplots(figsize=(9, 3.8))
    ax.plot(ts, ld_v, "r", lw=1.0, label="LD speed")
    ax.plot(ts, raw_v, color="0.7", lw=0.6, label="raw difference")
    ax.axhline(10.0, color="k", ls=":", label="10 mm/s threshold")
    ax.axvline(start, color="g", ls="--", lw=0.8, label=f"pedal starts ({start:.2f} s)")
    if t_cross is not None:
        ax.axvline(t_cross, color="r", ls="--", lw=0.8, label=f"LD > 10 mm/s ({t_cross:.2f} s)")
    ax.set_ylim(-40, 110)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (mm/s)")
    ax.set_title("Figure 15: differential output during a fast pedal depression")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    exp.files.append(_save(fig, out, "fig15.png"))
    vals.update({"pedal_start_s": start, "ld_cross_10_s": t_cross,
                 "ld_cross_delay_s": None if t_cross is None else t_cross - start})
    exp.values.update(vals)
    # judged by the paper's protocol (the differenced KF travel); the KF's velocity
    # state, a stronger competitor the paper did not try, is the third line (a value)
    exp.values["kf_state_beats_ld_and_kf_diff"] = bool(rms_kf < rms_ld and rms_kf < rms_kft)
    exp.claims += [
        Claim("LD speed error (RMS) lower than the differenced KF travel's",
              "LD usable, KF too noisy (Figure 14b)",
              {"ld": rms_ld, "kf_diff": rms_kft}, rms_ld < rms_kft),
        Claim("LD lags less than the KF-filtered travel", "KF has more delay",
              {"ld_s": lag_ld, "kf_diff_s": lag_kft}, lag_ld < lag_kft),
        Claim("held pedal: the differenced KF travel is noisier than the LD speed",
              "KF-filtered differential still too noisy",
              {"ld_rms": noise_ld, "kf_diff_rms": noise_kft}, noise_kft > noise_ld),
        Claim("held pedal: the differenced KF travel's noise reaches the 10 mm/s threshold",
              "unable to identify the pedal speed", peak_kft, peak_kft > 10.0),
        Claim("LD crosses 10 mm/s within 0.15 s of pedal movement", "0.1 s (0.7 -> 0.8 s)",
              vals["ld_cross_delay_s"],
              t_cross is not None and t_cross - start <= 0.15),
    ]
    return exp


def _first_above(t: np.ndarray, a: np.ndarray, b: np.ndarray, after: float) -> float | None:
    idx = np.flatnonzero((t >= after) & (a > b + 1e-3))
    return float(t[idx[0]]) if idx.size else None


def _ba_runs(params: PlantParams, name: str, quick: bool) -> dict[str, Any]:
    """``ba_runs`` on the pedal maneuver ``name`` (``quick``: the first 1.6 s)."""
    return ba_runs(params, make_maneuver(name, duration_s=1.6 if quick else None))


def ba_runs(params: PlantParams, m: Maneuver) -> dict[str, Any]:
    """One pedal maneuver with ``gpc-dz`` without and with brake assist (eq 24), the VBB
    on the same pedal beside it, and Figure 16's times: ``values`` holds when BA fires
    (``ba_trigger_s``), passes the no-BA EHB (``ba_over_no_ba_s``) and the VBB
    (``ba_over_vbb_s``), each None when it does not happen."""
    no_ba = simulate(m, make_controller("gpc-dz", params), params)
    with_ba = simulate(m, BrakeAssist(make_controller("gpc-dz", params)), params)
    assert no_ba.pedal is not None
    t = no_ba.t
    vbb = vbb_pressure(t, no_ba.pedal.travel_true_mm)
    start = no_ba.pedal.pedal_start_s or 0.0
    after = start + 0.05
    t_over_ehb = _first_above(t, with_ba.pressure, no_ba.pressure, after)
    t_over_vbb = None
    if t_over_ehb is not None:
        # overtaking the VBB: the first time BA's pressure exceeds it after being below
        below = np.flatnonzero((t >= after) & (with_ba.pressure < vbb))
        t_over_vbb = (_first_above(t, with_ba.pressure, vbb, float(t[below[0]]))
                      if below.size else None)
    return {"no_ba": no_ba, "with_ba": with_ba, "vbb": vbb,
            "values": {"pedal_start_s": start, "ba_trigger_s": with_ba.ba_trigger_s,
                       "ba_over_no_ba_s": t_over_ehb, "ba_over_vbb_s": t_over_vbb}}


def _plot_ba(runs: dict[str, Any], title: str) -> Any:
    from ehb.plot import plt

    no_ba, with_ba, t = runs["no_ba"], runs["with_ba"], runs["no_ba"].t
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, runs["vbb"], "b", lw=1.3, label="vacuum booster (VBB)")
    ax.plot(t, no_ba.pressure, "g", lw=1.3, label="EHB without BA")
    ax.plot(t, with_ba.pressure, "r", lw=1.3, label="EHB with BA")
    ax.plot(t, with_ba.pressure_ref, "k:", lw=0.8, label="EHB reference (eq 22)")
    if with_ba.brake_assist is not None:
        on = with_ba.brake_assist > 0
        if np.any(on):
            ax.axvspan(float(t[on][0]), float(t[on][-1]), color="r", alpha=0.08, label="BA on")
    ax.set_xlim(0.5, float(t[-1]))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wheel pressure (MPa)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


#: the paper's Figure 16 times (s): BA fires, BA passes the no-BA EHB, then the VBB
PAPER_FIG16_S = {"ba_trigger_s": 0.80, "ba_over_no_ba_s": 0.84, "ba_over_vbb_s": 0.88}
#: how close a reproduced Figure 16 time must come to the paper's (s)
FIG16_TOL_S = 0.03


def fig16(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figure 16: fast apply with the vacuum booster, the EHB, and the EHB with BA.

    Run on ``pedal-fast-apply`` (the ordering claim) and on ``pedal-panic-apply``
    (the profile shaped by the paper's timings, ``ehb.pedal.profiles``), whose
    times are judged against the paper's within ``FIG16_TOL_S``. A second figure
    brakes a car from 100 km/h (``ehb.vehicle``) with each of these pressures.
    """
    exp = Experiment("16", "fast apply: VBB, EHB without BA, EHB with BA")
    fast = _ba_runs(params, "pedal-fast-apply", quick)
    exp.files.append(_save(_plot_ba(fast, "Figure 16: pressure in a fast pedal depression "
                                          "(BA test)"), out, "fig16.png"))
    panic = _ba_runs(params, "pedal-panic-apply", quick)
    exp.files.append(_save(_plot_ba(panic, "Figure 16 timing: panic stab (pedal-panic-apply)"),
                           out, "fig16_panic.png"))
    v = fast["values"]
    exp.values.update(v)
    exp.values["panic"] = panic["values"]
    exp.claims.append(Claim(
        "with BA the pressure overtakes the no-BA EHB, then the VBB", "0.84 s, then 0.88 s",
        {"ba_over_no_ba_s": v["ba_over_no_ba_s"], "ba_over_vbb_s": v["ba_over_vbb_s"]},
        v["ba_over_no_ba_s"] is not None and v["ba_over_vbb_s"] is not None
        and v["ba_over_no_ba_s"] <= v["ba_over_vbb_s"]))
    what = {"ba_trigger_s": "BA fires", "ba_over_no_ba_s": "BA passes the no-BA EHB",
            "ba_over_vbb_s": "BA passes the VBB"}
    for key, paper_s in PAPER_FIG16_S.items():
        got = panic["values"][key]
        exp.claims.append(Claim(
            f"panic stab: {what[key]} within {FIG16_TOL_S:g} s of the paper's time",
            f"{paper_s:g} s", got, got is not None and abs(got - paper_s) <= FIG16_TOL_S))
    # the car from 100 km/h (quick runs end at 1.6 s; the pressure is held after the run)
    stop = stopping_figure({"pedal-fast-apply": fast, "pedal-panic-apply": panic})
    exp.values["stopping_100_km_h"] = stop["values"]
    exp.files.append(_save(stop["fig"], out, "fig16_stopping.png"))
    return exp




def _slow_runs(params: PlantParams, name: str) -> dict[str, SimResult]:
    m = make_maneuver(name)
    return {c: simulate(m, make_controller(c, params), params) for c in ("pid", "gpc-dz")}


def fig24(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 24-27: slow pedal apply and release, PID and GPC with dead zone."""
    from ehb.plot import plot_runs, save

    exp = Experiment("24", "slow pedal apply and release: PID (24, 25), GPC + dead zone (26, 27)")
    nums = {("pedal-slow-apply", "pid"): "24", ("pedal-slow-release", "pid"): "25",
            ("pedal-slow-apply", "gpc-dz"): "26", ("pedal-slow-release", "gpc-dz"): "27"}
    table: dict[str, dict[str, Any]] = {}
    for name in ("pedal-slow-apply", "pedal-slow-release"):
        runs = _slow_runs(params, name)
        m = make_maneuver(name)
        table[name] = {}
        for ctl, r in runs.items():
            met = compute_metrics(r, m).to_dict()
            met["max_excess_mpa"] = float(np.max(r.pressure - r.pressure_ref))
            met["actuator_starts"] = met["motor_starts"] + met["valve_switches"]
            table[name][ctl] = met
            n = nums[(name, ctl)]
            title = f"Figure {n}: {name[6:].replace('-', ' ')} ({ctl})"
            exp.files.append(save(plot_runs([r], title), out / f"fig{n}.png").name)
    exp.values["by_maneuver"] = table
    ap, rl = table["pedal-slow-apply"], table["pedal-slow-release"]
    exp.claims += [
        Claim("slow apply: GPC-DZ has fewer actuator starts than PID", "fewer start-stops",
              {c: ap[c]["actuator_starts"] for c in ap},
              ap["gpc-dz"]["actuator_starts"] < ap["pid"]["actuator_starts"]),
        Claim("slow apply: GPC-DZ overshoots the reference less than PID", "nearly no overshoot",
              {c: ap[c]["max_excess_mpa"] for c in ap},
              ap["gpc-dz"]["max_excess_mpa"] < ap["pid"]["max_excess_mpa"]),
        Claim("slow release: GPC-DZ has fewer actuator starts than PID", "fewer start-stops",
              {c: rl[c]["actuator_starts"] for c in rl},
              rl["gpc-dz"]["actuator_starts"] < rl["pid"]["actuator_starts"]),
        Claim("slow release: the motor does not start (GPC-DZ)", "um stays zero",
              rl["gpc-dz"]["motor_starts"], rl["gpc-dz"]["motor_starts"] == 0),
    ]
    return exp


FIGURES = {"10": fig10, "13": fig13, "16": fig16, "24": fig24}
ALIASES = {"11": "10", "14": "13", "15": "13", "25": "24", "26": "24", "27": "24"}
