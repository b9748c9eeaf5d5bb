"""The family benchmark's tables: by maneuver group, issue 13's targets, and JSON.

:func:`format_table` prints, per controller and maneuver group (or maneuver),
p50/p95/max over variants of every metric. A group's row holds, for each
statistic, its largest value over the group's maneuvers (the worst maneuver:
every metric is better smaller).

:func:`targets` judges issue 13's targets on the p95 over variants:

* overshoot on steps to 2, 5, 8, 12 MPa: the largest p95 of the four steps
  <= 1 % of the step, their largest max <= 2 %; and the same on the pressure
  as the controller reads it (``overshoot_seen_pct``), which takes the
  sensor's zero error, unseen where it is below 0, out of the judgement (an
  ``informative`` row, not one of the issue's targets); and the floor that
  error sets where the controller does not subtract it
  (``overshoot_floor_pct``: the overshoot of a reading settled exactly on the
  reference; informative too);
* t90 / full-PWM t90 on steps to 5, 8, 12 MPa: largest p95 <= 1.15;
* RMS error after 1 s on the 1 Hz sine <= 0.20 MPa, on ``sine`` <= 0.15 MPa,
  on the 10 and 20 MPa/s ramps (variants that can follow) <= 0.15 MPa;
* motor starts: on every maneuver a p95 no larger than ``pid-dz``'s (the
  value shown is the number of maneuvers where it is larger);
* valve switches on the 1 Hz sine: p95 <= 1/5 of the relay's p95.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from ehb.experiments.family import CONTROLLERS, DESIGNED, Stat, Table, VariantRun
from ehb.experiments.family_maneuvers import (
    GROUPS,
    METRICS,
    STEP_TARGETS_MPA,
    T90_TARGETS_MPA,
    FamilyManeuver,
    maneuver_set,
)

#: column heads of the metrics
METRIC_HEADS = {
    "overshoot_pct": "overshoot %",
    "t90_ratio": "t90/t90 full",
    "rms_after_1s_mpa": "RMS>1s MPa",
    "motor_starts": "motor starts",
    "valve_switches": "valve switch",
    "energy_j": "energy J",
    "overshoot_seen_pct": "os seen %",
    "overshoot_floor_pct": "os floor %",
}
STEP_KEYS = tuple(f"step-{t:g}" for t in STEP_TARGETS_MPA)
T90_KEYS = tuple(f"step-{t:g}" for t in T90_TARGETS_MPA)
SINE_1HZ = "sine-1hz"
RAMP_KEYS = ("ramp-10", "ramp-20")
#: the overshoot row again, on the pressure as the controller reads it (not a target of
#: the issue's: the same numbers with the sensor's unseen zero error taken out)
SEEN_ROW = "  the same, as read (sensor zero error out)"
#: the overshoot the sensor's zero error that the controller does not subtract sets: a
#: reading settled exactly on the reference (not a bound for one that settles short)
FLOOR_ROW = "  its floor: the zero error not subtracted"


def fmt(x: float) -> str:
    """A number in at most 6 characters: ``-`` for none, ``inf``, 3 significant digits."""
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    return f"{x:.2f}"


def _worst(stats: Sequence[Stat]) -> Stat:
    """The largest p50, p95 and max over ``stats`` (nan-free ones)."""
    def big(xs: list[float]) -> float:
        xs = [x for x in xs if not math.isnan(x)]
        return max(xs) if xs else math.nan
    return Stat(big([s.p50 for s in stats]), big([s.p95 for s in stats]),
                big([s.max for s in stats]), min((s.n for s in stats), default=0),
                max((s.excluded for s in stats), default=0),
                max((s.missing for s in stats), default=0))


def rows(table: Table, per_maneuver: bool = False,
         maneuvers: Sequence[FamilyManeuver] | None = None
         ) -> list[tuple[str, str, dict[str, Stat]]]:
    """``(controller, group or maneuver, {metric: Stat})`` in table order."""
    mans = tuple(maneuvers) if maneuvers is not None else maneuver_set()
    out = []
    for name in CONTROLLERS:
        if name not in table:
            continue
        if per_maneuver:
            for fm in mans:
                if fm.key in table[name]:
                    out.append((name, fm.key, table[name][fm.key]))
            continue
        for g in GROUPS:
            keys = [fm.key for fm in mans if fm.group == g and fm.key in table[name]]
            if keys:
                out.append((name, g, {m: _worst([table[name][k][m] for k in keys])
                                      for m in METRICS}))
    return out


def format_table(table: Table, per_maneuver: bool = False,
                 maneuvers: Sequence[FamilyManeuver] | None = None) -> str:
    """The table as text: one row per controller and group (or maneuver), p50/p95/max."""
    w = 18
    wc = max([18, *(len(c) for c in CONTROLLERS if c in table)])    # the controller column
    head1 = f"{'controller':{wc}s} {'maneuvers':18s}" + "".join(
        f" | {METRIC_HEADS[m]:^{w}s}" for m in METRICS)
    head2 = f"{'':{wc}s} {'':18s}" + "".join(
        f" | {'p50':>6s}{'p95':>6s}{'max':>6s}" for _ in METRICS)
    lines = [head1, head2, "-" * len(head1)]
    last = None
    for name, what, stats in rows(table, per_maneuver, maneuvers):
        label = name if name != last else ""
        if name != last and last is not None:
            lines.append("")
        last = name
        cells = "".join(f" | {fmt(s.p50):>6s}{fmt(s.p95):>6s}{fmt(s.max):>6s}"
                        for s in (stats[m] for m in METRICS))
        lines.append(f"{label:{wc}s} {what:18s}{cells}")
    return "\n".join(lines)


@dataclass(frozen=True)
class TargetRow:
    """One of issue 13's targets, per controller: the measured value (the p95, or
    for motor starts the number of maneuvers over ``pid-dz``'s), as shown, and
    whether it is met; or, ``informative``, a row judged by the same limits that
    explains one (the overshoot as the controller reads it)."""

    metric: str
    target: str
    value: dict[str, float]
    shown: dict[str, str]
    met: dict[str, bool]
    #: not one of the issue's targets: a row that explains one (shown without marks)
    informative: bool = False


def _p95(table: Table, name: str, keys: Sequence[str], metric: str) -> float:
    return _worst([table[name][k][metric] for k in keys if k in table[name]]).p95


def _max(table: Table, name: str, keys: Sequence[str], metric: str) -> float:
    return _worst([table[name][k][metric] for k in keys if k in table[name]]).max


def _le(x: float, limit: float) -> bool:
    return not math.isnan(x) and x <= limit


def targets(table: Table) -> list[TargetRow]:
    """Issue 13's targets on ``table`` (module notes), for every controller in it."""
    names = [c for c in CONTROLLERS if c in table]
    out: list[TargetRow] = []

    def overshoot_row(metric: str, label: str, informative: bool = False) -> None:
        value, shown, met = {}, {}, {}
        for c in names:
            p95, mx = _p95(table, c, STEP_KEYS, metric), _max(table, c, STEP_KEYS, metric)
            value[c], shown[c] = p95, f"{fmt(p95)} (max {fmt(mx)})"
            met[c] = _le(p95, 1.0) and _le(mx, 2.0)
        out.append(TargetRow(label, "<= 1 (max <= 2)", value, shown, met, informative))

    overshoot_row("overshoot_pct", "overshoot, steps to 2, 5, 8, 12 MPa (% of step)")
    overshoot_row("overshoot_seen_pct", SEEN_ROW, informative=True)
    overshoot_row("overshoot_floor_pct", FLOOR_ROW, informative=True)

    def simple(metric: str, keys: Sequence[str], label: str, limit: float) -> None:
        v = {c: _p95(table, c, keys, metric) for c in names}
        out.append(TargetRow(label, f"<= {limit:g}", v, {c: fmt(x) for c, x in v.items()},
                             {c: _le(x, limit) for c, x in v.items()}))

    simple("t90_ratio", T90_KEYS, "t90 / full-PWM t90, steps to 5, 8, 12 MPa", 1.15)
    simple("rms_after_1s_mpa", (SINE_1HZ,), "RMS error after 1 s, 1 Hz +-2 MPa sine (MPa)",
           0.20)
    simple("rms_after_1s_mpa", ("sine",), "RMS error after 1 s, `sine` 0.5 Hz +-3 MPa (MPa)",
           0.15)
    simple("rms_after_1s_mpa", RAMP_KEYS, "RMS error after 1 s, ramps 10, 20 MPa/s (MPa)",
           0.15)

    if "pid-dz" in table:
        value, shown, met = {}, {}, {}
        for c in names:
            keys = [k for k in table[c] if k in table["pid-dz"]]
            over = sum(not _le(table[c][k]["motor_starts"].p95,
                               table["pid-dz"][k]["motor_starts"].p95) for k in keys)
            value[c], shown[c], met[c] = float(over), f"{over}/{len(keys)} over", over == 0
        out.append(TargetRow("motor starts, every maneuver", "<= pid-dz's", value, shown,
                             met))

    if "relay" in table and SINE_1HZ in table["relay"]:
        limit = table["relay"][SINE_1HZ]["valve_switches"].p95 / 5.0
        v = {c: _p95(table, c, (SINE_1HZ,), "valve_switches") for c in names}
        out.append(TargetRow("valve switches, 1 Hz sine", f"<= relay/5 = {fmt(limit)}",
                             v, {c: fmt(x) for c, x in v.items()},
                             {c: _le(x, limit) for c, x in v.items()}))
    return out


def format_targets(table: Table) -> str:
    """Issue 13's target table as text: p95 over variants per controller, met or not."""
    rows_ = targets(table)
    names = [c for c in CONTROLLERS if c in table]
    w0, w1, w = 48, 16, 19
    lines = [f"{'metric (p95 over variants)':{w0}s} {'target':{w1}s}"
             + "".join(f" {c:>{w}s}" for c in names),
             "-" * (w0 + w1 + 1 + (w + 1) * len(names))]
    for r in rows_:
        cells = "".join(f" {r.shown[c] + (' ok' if r.met[c] and not r.informative else ''):>{w}s}"
                        for c in names)
        lines.append(f"{r.metric:{w0}s} {r.target:{w1}s}{cells}")
    counts = []
    for c in names:
        first = next(iter(table[c].values()))["energy_j"]  # every run has an energy
        counts.append(f"{first.n}/{first.n + first.missing + first.excluded}")
    lines.append(f"{'variants with numbers (the rest failed)':{w0}s} {'':{w1}s}"
                 + "".join(f" {x:>{w}s}" for x in counts))
    lines.append("('ok': the target is met)")
    return "\n".join(lines)


def targets_markdown(table: Table) -> str:
    """Issue 13's target table as a Markdown table (for the README and reports)."""
    names = [c for c in CONTROLLERS if c in table]
    lines = ["| metric (p95 over variants) | target | " + " | ".join(names) + " |",
             "|---|---|" + "---|" * len(names)]
    for r in targets(table):
        cells = " | ".join(r.shown[c] + (" **met**" if r.met[c] and not r.informative else "")
                           for c in names)
        lines.append(f"| {r.metric} | {r.target} | {cells} |")
    counts = []
    for c in names:
        first = next(iter(table[c].values()))["energy_j"]
        counts.append(f"{first.n}/{first.n + first.missing + first.excluded}")
    lines.append("| variants with numbers | | " + " | ".join(counts) + " |")
    return "\n".join(lines)


def _clean(x: Any) -> Any:
    """JSON has no nan or inf: ``null`` for not applicable, strings for infinities."""
    if isinstance(x, float):
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def to_json(runs: Sequence[VariantRun], table: Table, counts: dict[str, int],
            meta: dict[str, Any]) -> dict[str, Any]:
    """Everything of a benchmark run as one JSON-ready object.

    Keys: ``meta`` (as given: date, machine, wall time, ...), ``cannot_follow``
    (per ramp, how many variants cannot follow it), ``table``
    (``[controller][maneuver][metric]`` -> ``p50``, ``p95``, ``max``, ``n``,
    ``excluded``, ``missing``), ``targets`` (issue 13's, with ``met`` for the
    designed controller and the others) and ``variants`` (every run's numbers).
    """
    return _clean({
        "meta": meta,
        "cannot_follow": counts,
        "table": {c: {k: {m: asdict(s) for m, s in per.items()} for k, per in t.items()}
                  for c, t in table.items()},
        "targets": [asdict(r) for r in targets(table)],
        "designed_controller": DESIGNED,
        "variants": [asdict(r) for r in runs],
    })
