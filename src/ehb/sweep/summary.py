"""A sweep's summary: counts, throughput and the spread of the key metrics.

Computed from the Parquet parts (only the columns it needs), so it covers
every run of the sweep, resumed or not. Percentiles are numpy's (linear
interpolation) over the runs where the metric applies (``null`` values, a
failed run's or a step-only metric on another maneuver, are left out; ``n``
says how many counted).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa

from ehb.sweep.execute import INVALID, Outcome
from ehb.sweep.spec import SweepSpec
from ehb.sweep.store import read_columns

#: the metrics the summary and the plots show, with their units
KEY_METRICS: dict[str, str] = {
    "overshoot_mpa": "MPa",
    "t90_s": "s",
    "rms_error_mpa": "MPa",
    "motor_starts": "-",
    "valve_switches": "-",
    "energy_j": "J",
}


def spread(values: np.ndarray) -> dict[str, Any]:
    """``n``, ``p5``, ``p50``, ``p95``, ``max`` of the finite ``values`` (None if none)."""
    x = values[np.isfinite(values)]
    if x.size == 0:
        return {"n": 0, "p5": None, "p50": None, "p95": None, "max": None}
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "p5": float(p5), "p50": float(p50), "p95": float(p95),
            "max": float(np.max(x))}


def as_float(table: pa.Table, name: str) -> np.ndarray:
    """A numeric column as floats, ``null`` as NaN."""
    col = table.column(name).cast(pa.float64())
    return np.asarray(col.fill_null(float("nan")).to_numpy(zero_copy_only=False), dtype=float)


def as_text(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_pylist(), dtype=object)


def summarize(spec: SweepSpec, out: Any, outcome: Outcome, notes: list[str]) -> dict[str, Any]:
    """The summary of the sweep in ``out`` (what ``--json`` prints and ``summary.json`` holds).

    Keys: ``runs``, ``ok``, ``failed``, ``invalid``, ``wall_time_s`` (this
    invocation), ``plant_seconds`` (simulated by it), ``plant_seconds_per_s``
    (over ``wall_time_s``), ``run_wall_time_s`` and ``run_plant_seconds_per_s``
    (the same without the cluster's start and the workers' warm-up),
    ``resumed_runs`` (done before it started), ``computed_runs``, ``workers``,
    ``chunk_runs``, ``worker_busy_pct`` (time the workers spent in runs over
    workers x ``run_wall_time_s``: what the chunking and scheduling leave
    idle is the rest), ``fingerprint``, ``notes`` (clipping), ``errors``
    (the first few distinct errors) and ``metrics``: per controller, per
    maneuver, per metric of ``KEY_METRICS`` the spread (``n``, ``p5``, ``p50``,
    ``p95``, ``max``).
    """
    cols = ["run_id", "maneuver", "controller", "status", "error", *KEY_METRICS]
    table = read_columns(out, cols)
    status = as_text(table, "status")
    ctrl, man = as_text(table, "controller"), as_text(table, "maneuver")
    metrics: dict[str, dict[str, dict[str, Any]]] = {}
    ok = status == "ok"
    for c in spec.controllers:
        metrics[c] = {}
        for m in spec.maneuvers:
            sel = ok & (ctrl == c) & (man == m)
            metrics[c][m] = {k: spread(as_float(table, k)[sel]) for k in KEY_METRICS}
    errors = as_text(table, "error")
    distinct = sorted({str(e) for e in errors[status != "ok"] if e is not None})
    wall, run_wall = outcome.wall_time_s, outcome.run_wall_s
    return {
        "runs": int(table.num_rows),
        "ok": int(np.count_nonzero(ok)),
        "failed": int(np.count_nonzero(status == "failed")),
        "invalid": int(np.count_nonzero(status == INVALID)),
        "unique_run_ids": len(set(table.column("run_id").to_pylist())),
        "spec_runs": spec.n_runs,
        "wall_time_s": wall,
        "plant_seconds": outcome.plant_s,
        "plant_seconds_per_s": outcome.plant_s / wall if wall > 0 else None,
        "run_wall_time_s": run_wall,
        "run_plant_seconds_per_s": outcome.plant_s / run_wall if run_wall > 0 else None,
        "resumed_runs": outcome.done_before,
        "computed_runs": outcome.computed,
        "workers": outcome.workers,
        "chunk_runs": outcome.chunk_runs,
        "worker_busy_pct": (100.0 * outcome.busy_s / (outcome.workers * run_wall)
                            if run_wall > 0 and outcome.workers else None),
        "fingerprint": spec.fingerprint,
        # the GPC's calibration for every set (--models), None: each set's own
        "calibration": spec.models.describe() if spec.models is not None else None,
        "notes": notes,
        "errors": distinct[:10],
        "metrics": metrics,
    }
