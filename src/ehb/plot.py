"""Figures of closed-loop runs: pressure over time, with both PWM commands below.

Every figure is a function returning a matplotlib ``Figure``; ``save`` writes
it as PNG. The non-interactive Agg backend is used, so figures work headless.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ehb.results import SimResult  # noqa: E402


def plot_runs(results: Sequence[SimResult], title: str = "") -> Figure:
    """Wheel pressure, motor PWM and valve PWM of one or more runs on one time axis."""
    fig, (ax_p, ax_m, ax_v) = plt.subplots(
        3, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [2.2, 1, 1]})
    first = results[0]
    ax_p.plot(first.t, first.pressure_ref, "k--", lw=1.2, label="reference")
    for r in results:
        label = r.controller if len(results) > 1 else "wheel pressure"
        if len(results) == 1:
            ax_p.plot(r.t, r.pressure_measured, color="0.75", lw=0.6, label="measured (sensor)")
        ax_p.plot(r.t, r.pressure, lw=1.4, label=label)
        ax_m.plot(r.t, r.motor_pwm, lw=1.0, label=r.controller)
        ax_v.plot(r.t, r.valve_pwm, lw=1.0, label=r.controller)
    ax_p.set_ylabel("pressure (MPa)")
    ax_m.set_ylabel("motor PWM (-)")
    ax_v.set_ylabel("valve PWM (-)")
    ax_v.set_xlabel("time (s)")
    for ax in (ax_m, ax_v):
        ax.set_ylim(-0.05, 1.05)
    for ax in (ax_p, ax_m, ax_v):
        ax.grid(True, alpha=0.3)
    ax_p.legend(loc="best", fontsize=8)
    if len(results) > 1:
        ax_m.legend(loc="upper right", fontsize=7)
    ax_p.set_title(title or f"{first.maneuver}: {', '.join(r.controller for r in results)}")
    fig.tight_layout()
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG and close it."""
    from ehb.io import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:       # never a half-drawn PNG under its name
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path
