"""Figures of the fault matrix: one case, pressure and commands with its events marked."""

from __future__ import annotations

from matplotlib.figure import Figure

from ehb.faults.matrix import CaseRun
from ehb.plot import plot_runs


def case_figure(run: CaseRun) -> Figure:
    """``plot_runs`` of the case with the fault, observability, detection and fallback marked."""
    r = run.result
    title = f"{r.maneuver}: {run.fault.spec if run.fault is not None else 'no fault'}"
    if run.detector is not None:
        title += f" (found by {run.detector})"
    fig = plot_runs([r], title)
    ax_p = fig.axes[0]
    marks = (("fault", run.fault.t_s if run.fault is not None else None, "tab:red"),
             ("observable", run.t_observable_s, "tab:orange"),
             ("detected", run.t_detect_s, "tab:purple"),
             ("fallback", run.t_fallback_s, "tab:green"))
    for label, t, color in marks:
        if t is not None:
            for ax in fig.axes:
                ax.axvline(t, color=color, lw=0.9, ls=":",
                           label=f"{label} {t:.2f} s" if ax is ax_p else None)
    ax_p.legend(loc="best", fontsize=7)
    return fig
