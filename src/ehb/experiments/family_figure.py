"""``ehb reproduce``'s family experiment: the family benchmark on a few held-out variants.

``bench/family.py`` runs the benchmark on 50 evaluation variants of ``wide``
(docs/family-bench.md); the report runs the same code on
:data:`REPORT_VARIANTS` of them (2 with ``--quick``), so that every report
shows the whole user's chain (bench record -> identification -> ``ehb design``
-> run) on units it was not designed on, next to the shipped GPC, the PID and
the full-power relay. It writes ``family.png`` (per controller, each variant's
step overshoot, rise against its full-PWM rise, and RMS tracking error on the
sines), ``family-table.txt`` (issue 13's targets and the p50/p95/max table)
and the numbers into ``results.json``. The family's variants replace the
plant of ``--params`` here: the experiment is about units other than yours.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ehb.experiments.claims import Experiment
from ehb.experiments.family import (
    CONTROLLERS,
    FAMILY,
    SPLIT,
    VariantRun,
    aggregate,
    cannot_follow_counts,
    run_family,
)
from ehb.experiments.family_table import format_table, format_targets, targets
from ehb.io import write_text
from ehb.params import PlantParams
from ehb.plot import plt, save

#: evaluation variants the report runs (``bench/family.py`` runs 50)
REPORT_VARIANTS = 6
QUICK_VARIANTS = 2

#: the figure's panels: title, maneuver keys, metric
PANELS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("step overshoot, % of the step (2-12 MPa)", ("step-2", "step-5", "step-8", "step-12"),
     "overshoot_pct"),
    ("t90 / the variant's full-PWM t90 (5-12 MPa)", ("step-5", "step-8", "step-12"),
     "t90_ratio"),
    ("RMS error after 1 s, sines 0.5-2 Hz, MPa", ("sine-0.5hz", "sine-1hz", "sine-2hz"),
     "rms_after_1s_mpa"),
    ("RMS error after 1 s, ramps 10-20 MPa/s, MPa", ("ramp-10", "ramp-20"),
     "rms_after_1s_mpa"),
)


def _values(runs: list[VariantRun], name: str, keys: tuple[str, ...], metric: str
            ) -> list[float]:
    out = []
    for r in runs:
        for k in keys:
            x = r.metrics.get(name, {}).get(k, {}).get(metric, math.nan)
            if not math.isnan(x) and not r.cannot_follow.get(k, False):
                out.append(x)
    return out


def plot_family(runs: list[VariantRun]) -> Any:
    """Per panel (:data:`PANELS`) and controller, every variant's value and their median."""
    names = [c for c in CONTROLLERS if any(c in r.metrics for r in runs)]
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(10, 2.4 * len(PANELS)), sharex=True)
    rng = np.random.default_rng(0)                 # horizontal jitter of the dots only
    for ax, (title, keys, metric) in zip(np.atleast_1d(axes), PANELS, strict=True):
        for j, name in enumerate(names):
            v = np.asarray(_values(runs, name, keys, metric))
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            ax.plot(j + rng.uniform(-0.18, 0.18, v.size), v, "o", ms=3, alpha=0.6)
            ax.plot([j - 0.3, j + 0.3], [np.median(v)] * 2, "k-", lw=2)
        ax.set_title(title, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    ax.set_xticks(range(len(names)))
    # "gpc-dz+pred+stop (designed)": the controller, its options and its kind on three
    # lines, so that ten labels fit side by side
    ax.set_xticklabels([n.replace("gpc-dz+", "gpc-dz\n+").replace(" (", "\n(")
                        for n in names], fontsize=7)
    fig.suptitle(f"{len(runs)} held-out variants of '{FAMILY}' ({SPLIT} split): each dot a "
                 "run, the bar the median", fontsize=10)
    fig.tight_layout()
    return fig


def family(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """The family benchmark on :data:`REPORT_VARIANTS` evaluation variants (module notes)."""
    n = QUICK_VARIANTS if quick else REPORT_VARIANTS
    runs = run_family(n, workers=max(1, min(2, os.cpu_count() or 1)))
    table = aggregate(runs)
    text = (f"{n} evaluation variants of '{FAMILY}' (bench/family.py runs 50)\n\n"
            + format_targets(table) + "\n\n" + format_table(table) + "\n")
    exp = Experiment("family", f"the whole chain on {n} held-out variants of the '{FAMILY}' "
                               "family: designed per variant, shipped, PID, relay")
    write_text(out / "family-table.txt", text)
    fig = save(plot_family(runs), out / "family.png")
    exp.files += [fig.name, "family-table.txt"]
    exp.values["variants"] = n
    exp.values["table"] = text
    exp.values["targets_p95"] = {r.metric: {c: r.value[c] for c in r.value}
                                 for r in targets(table)}
    exp.values["cannot_follow"] = cannot_follow_counts(runs)
    errors = {f"{r.index}: {k}": e for r in runs for k, e in r.errors.items()}
    if errors:
        exp.values["errors"] = errors
    return exp


FIGURES = {"family": family}
