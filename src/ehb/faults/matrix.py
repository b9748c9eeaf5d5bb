"""The fault matrix: every fault kind on the maneuvers it matters for, detected or not.

One case is one fault injected at a time when it matters in one maneuver, run
in closed loop with the ``gpc-dz`` controller behind the :class:`Supervisor`,
on a :class:`FaultyPlant` around the library plant, with a healthy twin that
tells when the fault becomes observable. The nominal runs (the same maneuvers
without a fault) count the false alarms.

Times in a case (s): ``t_fault_s`` injection, ``t_observable_s`` the first
control sample at or after the tick at which the fault became observable
(``FaultyPlant``), ``t_detect_s`` the supervisor's (or, for
``controller-loss``, the unit watchdog's) detection. ``detection_time_s`` is
``t_detect_s - t_observable_s``, or 0 where the detection came first (a frozen
reading found by the unit's count of repeated samples before it moved 3 sigma
off the healthy unit's); a detection before the fault itself keeps its negative
time and is listed in the targets' ``detected_before_fault``; ``safe_time_s``
from detection to the first tick with motor and valve 6 both off;
``fallback_time_s`` from detection to the fallback. ``max_pressure_error_mpa``
is the largest difference of the wheel pressure from the same run without the
fault, from the injection until the fallback (or the end): what the fault did
before the fallback took over; ``fallback_pressure_mpa`` the wheel pressure at
the end of the run, in fallback, under the driver's pedal force.
``below_fallback_mpa`` is the largest shortfall of the wheel pressure, from the
injection on, below what the driver is owed: the hydraulic fallback's pressure
for the driver's force at that time (``fallback.fallback_pressure_mpa``: the
master cylinder behind the lines' lag), or the fault-free by-wire run's where
that is lower (during a fast apply the pump's dead time keeps the by-wire
pressure below the master cylinder's for a moment, with or without a fault).
``below_fallback_s`` is how long it is short by more than
``BELOW_FALLBACK_TOL_MPA``. The target: no fault leaves the driver with less
than the fallback. ``late_reason`` says, for an observable case found later
than ``DETECT_WITHIN_S`` (or not at all), why (``LATE``, by kind).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ehb.control.base import Controller
from ehb.faults.fallback import fallback_pressure_mpa, force_for_reference_n
from ehb.faults.monitor import Supervisor
from ehb.faults.plant import FaultyPlant
from ehb.faults.spec import KINDS, Fault
from ehb.faults.thresholds import WINDOW, MonitorSettings
from ehb.params import PlantParams
from ehb.pedal.pfs import PFSParams
from ehb.plant import SensedPlant
from ehb.results import SimResult
from ehb.sim.controllers import PlantModels, gpc_from_models
from ehb.sim.loop import simulate
from ehb.sim.maneuvers import Maneuver, make_maneuver

#: the matrix's maneuvers and when a fault matters in each (s): while the
#: pressure rises (step, pedal-fast-apply, track's rise to 8 MPa) or falls
#: (pedal-slow-release), with the release-side fault in track's fall to 5 MPa
MANEUVERS: dict[str, float] = {"step": 0.3, "track": 2.65, "pedal-fast-apply": 0.9,
                               "pedal-slow-release": 1.5}
RELEASE_TIMES: dict[str, float] = {"track": 4.62}
#: in quick mode a run ends this long after the fault (s)
QUICK_AFTER_S = 0.6

#: why a fault cannot be seen where the matrix finds it not observable
NOT_OBSERVABLE = {
    "valve-stuck-closed": "valve 6 is not commanded in this maneuver after the fault, so a "
                          "closed valve changes nothing the unit reports",
    "sensor-stuck": "the reading stays within the noise of the stuck value",
}


#: why an observable case is found later than ``DETECT_WITHIN_S``, by kind: what its
#: signature in 30 ms is against the noise the detectors work at (docs/faults.md)
LATE = {
    "sensor-drift": "5 kPa per control period, a quarter of the sensor noise, and the loop "
                    "follows the reading; a slope of 5 kPa per period stands six standard "
                    "deviations above the noise only over 20 readings or more, so the rise "
                    "check waits for the motor to be off for 30 periods",
    "leak": "36 kPa per period at 8 MPa, within the noise of two 30 ms means; in closed loop "
            "the controller holds the pressure against it with the motor at the input that "
            "holds at stall, where eq 17 is not judged, so it is found when motor and "
            "valve rest",
    "sensor-stuck": "frozen at or below 3 sigma, where a healthy sensor's readings clip at 0 "
                    "and repeat anyway; found when the pump should have raised the pressure",
    "sensor-dropout": "frozen at or below 3 sigma, where a healthy sensor's readings clip at 0 "
                      "and repeat anyway, and over before the pump raises the pressure",
}


@lru_cache(maxsize=4)
def monitor_models(params: PlantParams, seed: int = 0) -> tuple[PlantModels, float, float]:
    """The identified models (as ``identified_models``), and eq 17's one-step RMS error and
    the RMS of its window sums (MPa) on the identification's validation records."""
    from ehb.ident.bench import BenchSettings, run_bench
    from ehb.ident.identify import identify_depressurize, identify_pressurize

    ds = run_bench(params, BenchSettings(seed=seed))
    # the residual is eq 17 in the pressure itself: the monitor's thresholds are in MPa
    press = identify_pressurize(ds, output_map=False, tail_s=0.0)
    models = PlantModels.from_stages(press, identify_depressurize(ds))
    m = press.model
    k0 = max(m.na, m.delay_samples + m.b.size)
    res = [(y - m.predict(u, y))[k0:] for u, y in (press.records[i] for i in press.validation)]
    r = np.concatenate(res)
    rw = np.concatenate([np.convolve(x, np.ones(WINDOW), mode="valid") for x in res])
    return models, float(np.sqrt(np.mean(r ** 2))), float(np.sqrt(np.mean(rw ** 2)))


def driver_force(maneuver: Maneuver) -> Callable[[float], float]:
    """The driver's pedal force (N) over time: on the PFS (eq 19) for pedal maneuvers,
    else the force that asks for the reference (eq 22 inverted)."""
    pfs = PFSParams()
    profile = maneuver.pedal
    if profile is not None:
        return lambda t: float(pfs.force(profile.travel(np.array(t))))
    return lambda t: float(force_for_reference_n(maneuver.reference(np.array([t]))[0], pfs))


def bench_unit_faults(faults: Sequence[Fault], maneuver: Maneuver | None, params: PlantParams,
                      seed: int, control_dt_s: float) -> tuple[FaultyPlant, float | None]:
    """The bench unit's side of ``faults``: the library plant with them (the driver's
    force for the fallback from ``maneuver``; none without one), and when the controller
    is lost (s, or None). ``controller-loss`` is played by the unit
    (``commands_lost_from_s``: its own watchdog then acts), not by the plant."""
    lost = [f.t_s for f in faults if f.kind == "controller-loss"]
    plant = FaultyPlant(SensedPlant(params, seed),
                        [f for f in faults if f.kind != "controller-loss"],
                        pedal_force_n=None if maneuver is None else driver_force(maneuver),
                        control_period_ticks=round(control_dt_s / params.solver.plant_dt_s))
    return plant, (min(lost) if lost else None)


@dataclass(frozen=True)
class CaseRun:
    """One run of the matrix: the record and what the plant and supervisor saw."""

    result: SimResult
    fault: Fault | None
    t_observable_s: float | None
    t_detect_s: float | None
    detector: str | None
    t_safe_s: float | None
    t_fallback_s: float | None
    driver_force_n: Callable[[float], float] = lambda t: 0.0


def supervised(controller: Controller | None, params: PlantParams | None = None) -> Supervisor:
    """``controller`` (default: ``gpc-dz`` on the identified models) behind the supervisor,
    its thresholds derived from ``params`` and the models identified on its virtual bench
    (``monitor_models``). The unit's reports and requests are attached by the caller
    (``Supervisor.attach_unit``; the bench's controller node does it itself)."""
    p = params if params is not None else PlantParams()
    models, rms, rms_w = monitor_models(p)
    settings = MonitorSettings.derive(p, models.motor_model, models.valve_model, rms, rms_w)
    inner = controller if controller is not None else gpc_from_models(models, dead_zone=True)
    return Supervisor(inner, models.motor_model, models.motor_map, models.valve_map, settings)


def run_case(fault: Fault | None, maneuver: Maneuver, params: PlantParams | None = None,
             seed: int = 0) -> CaseRun:
    """Run one fault (or none) through ``maneuver`` with ``gpc-dz`` behind the supervisor."""
    p = params if params is not None else PlantParams()
    sup = supervised(None, p)
    plant = FaultyPlant(SensedPlant(p, seed), [fault] if fault is not None else [],
                        twin=SensedPlant(p, seed), pedal_force_n=driver_force(maneuver),
                        control_period_ticks=round(sup.dt_s / p.solver.plant_dt_s),
                        fallback_after_s=sup.settings.fallback_after_s)
    sup.attach_unit(current_source=lambda: plant.last_reading.motor_current_a,
                    supply_source=lambda: plant.last_reading.supply_v,
                    repeats_source=plant.repeats_count, drive_source=plant.valve_faults,
                    on_safe=plant.request_safe, on_fallback=plant.request_fallback)
    result = simulate(maneuver, sup, p, seed=seed, plant=plant)
    dt, ctrl = plant.dt_s, plant.n_ctrl
    t_obs = None
    if plant.observable_tick is not None:
        t_obs = math.ceil(plant.observable_tick / ctrl) * ctrl * dt   # the controller's sample
    t_det, who = (sup.detection if sup.detection is not None else (None, None))
    if plant.unit_safe_tick is not None and (t_det is None or plant.unit_safe_tick * dt < t_det):
        t_det, who = plant.unit_safe_tick * dt, "watchdog"
    return CaseRun(result, fault, t_obs, t_det, who,
                   None if plant.safe_tick is None else plant.safe_tick * dt,
                   None if plant.fallback_tick is None else plant.fallback_tick * dt,
                   plant.pedal_force_n or (lambda t: 0.0))


def fault_time(kind: str, maneuver_name: str) -> float:
    """When the matrix injects ``kind`` into ``maneuver_name`` (s)."""
    if kind == "valve-stuck-closed" and maneuver_name in RELEASE_TIMES:
        return RELEASE_TIMES[maneuver_name]
    return MANEUVERS[maneuver_name]


def case_row(run: CaseRun, nominal: SimResult) -> dict[str, Any]:
    """The JSON object of one case (module notes for the keys); ``nominal`` is the same
    maneuver without the fault (same seed)."""
    r, f = run.result, run.fault
    if f is None or nominal.t.shape != r.t.shape:
        raise ValueError("case_row needs a fault case and its nominal run of the same length")
    t_det = run.t_detect_s
    end = run.t_fallback_s if run.t_fallback_s is not None else r.t[-1]
    window = (r.t >= f.t_s) & (r.t <= end)
    err = np.abs(r.pressure - nominal.pressure)[window]
    reason = None
    if run.t_observable_s is None:
        reason = NOT_OBSERVABLE.get(f.kind, "the fault changed nothing the unit reports "
                                            "before the run ended")
    elif t_det is None:
        reason = "observable, but no detector fired (see docs/faults.md)"
    late = None
    if run.t_observable_s is not None and (t_det is None or
                                           t_det - run.t_observable_s > DETECT_WITHIN_S + 1e-9):
        late = LATE.get(f.kind, "see docs/faults.md")
    force = np.array([run.driver_force_n(float(t)) for t in r.t])
    owed = np.minimum(fallback_pressure_mpa(r.t, force), nominal.pressure)
    short = owed - r.pressure
    after = r.t >= f.t_s
    below = float(max(short[after].max(), 0.0)) if np.any(after) else 0.0
    below_s = float(np.count_nonzero(short[after] > BELOW_FALLBACK_TOL_MPA)
                    * (r.t[1] - r.t[0])) if r.t.size > 1 else 0.0
    return {
        "fault": f.spec, "kind": f.kind, "maneuver": r.maneuver,
        "detected": t_det is not None, "detector": run.detector,
        "t_fault_s": f.t_s, "t_observable_s": run.t_observable_s, "t_detect_s": t_det,
        # 0 when found after the fault but before the reading moved 3 sigma off the
        # healthy unit's (the unit's count of repeated samples finds a frozen reading
        # sooner); negative, as measured, when found before the fault (a false alarm)
        "detection_time_s": (None if t_det is None or run.t_observable_s is None
                             else round(t_det - run.t_observable_s if t_det < f.t_s - 1e-9
                                        else max(t_det - run.t_observable_s, 0.0), 6)),
        "safe_time_s": (None if t_det is None or run.t_safe_s is None
                        else round(run.t_safe_s - t_det, 6)),
        "fallback_time_s": (None if t_det is None or run.t_fallback_s is None
                            else round(run.t_fallback_s - t_det, 6)),
        "max_pressure_error_mpa": float(err.max()) if err.size else None,
        "fallback_pressure_mpa": (round(float(r.pressure[-1]), 4)
                                  if run.t_fallback_s is not None else None),
        "not_detectable_reason": reason,
        "late_reason": late,
        "below_fallback_mpa": round(below, 4),
        "below_fallback_s": round(below_s, 6),
    }


def fault_matrix(params: PlantParams | None = None, quick: bool = False,
                 kinds: tuple[str, ...] | None = None,
                 maneuvers: tuple[str, ...] | None = None,
                 on_run: Callable[[CaseRun], None] | None = None) -> dict[str, Any]:
    """Every fault kind x every maneuver, and the nominal runs: ``{"cases", "false_alarms"}``.

    ``quick`` ends each run ``QUICK_AFTER_S`` after the fault (the nominal runs
    the same lengths); ``on_run`` sees each run (for figures).
    """
    names = maneuvers if maneuvers is not None else tuple(MANEUVERS)
    cases, nominal = [], []
    false_alarms = 0
    runs: dict[tuple[str, float], SimResult] = {}
    for name in names:
        runs_of = {k: fault_time(k, name) for k in (kinds if kinds is not None else KINDS)}
        durations = {t + QUICK_AFTER_S for t in runs_of.values()} if quick else {None}
        for dur in sorted(durations, key=lambda d: -1.0 if d is None else d):
            base = make_maneuver(name, dur)
            run = run_case(None, base, params)
            runs[name, base.duration_s] = run.result
            false_alarms += run.t_detect_s is not None
            nominal.append({"maneuver": name, "duration_s": base.duration_s,
                            "detected": run.t_detect_s is not None, "detector": run.detector,
                            "t_detect_s": run.t_detect_s})
        for kind, t_f in runs_of.items():
            m = make_maneuver(name, t_f + QUICK_AFTER_S if quick else None)
            run = run_case(Fault(kind, t_f), m, params)
            if on_run is not None:
                on_run(run)
            cases.append(case_row(run, runs[name, m.duration_s]))
    return {"cases": cases, "false_alarms": false_alarms, "nominal": nominal,
            "targets": targets(cases, false_alarms)}


#: the issue's targets: detection within 3 control periods, safe within 1 more
DETECT_WITHIN_S = 0.03
SAFE_WITHIN_S = 0.01
#: a shortfall below the fallback's pressure counts above this (MPa): five sigmas of
#: the default sensor's noise, what the by-wire loop's own ripple can be
BELOW_FALLBACK_TOL_MPA = 0.1


def targets(cases: list[dict[str, Any]], false_alarms: int) -> dict[str, Any]:
    """Which targets hold: every detectable case detected in time, safe in time, no false alarm."""
    detectable = [c for c in cases if c["t_observable_s"] is not None]
    early = [c["fault"] + " " + c["maneuver"] for c in cases
             if c["t_detect_s"] is not None and c["t_detect_s"] < c["t_fault_s"] - 1e-9]
    late = [c["fault"] + " " + c["maneuver"] for c in detectable
            if c["detection_time_s"] is None or c["detection_time_s"] > DETECT_WITHIN_S + 1e-9]
    in_time = sum(1 for c in detectable if c["fault"] + " " + c["maneuver"] not in late + early)
    slow = [c["fault"] + " " + c["maneuver"] for c in detectable
            if c["detected"] and (c["safe_time_s"] is None
                                  or c["safe_time_s"] > SAFE_WITHIN_S + 1e-9)]
    short = [c["fault"] + " " + c["maneuver"] for c in cases
             if c.get("below_fallback_mpa", 0.0) > BELOW_FALLBACK_TOL_MPA]
    return {"detect_within_s": DETECT_WITHIN_S, "safe_within_s": SAFE_WITHIN_S,
            "observable_cases": len(detectable),
            "detected_in_time": in_time, "late_or_missed": late,
            "not_safe_in_time": slow, "false_alarms": false_alarms,
            "below_fallback": short, "below_fallback_tol_mpa": BELOW_FALLBACK_TOL_MPA,
            "detected_before_fault": early,
            "all_met": (not late and not slow and false_alarms == 0 and not short
                        and not early)}
