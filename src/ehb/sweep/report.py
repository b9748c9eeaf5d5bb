"""A sweep's figures and ``index.html``: where each controller breaks.

Per metric of ``KEY_METRICS``: its distribution per controller (box from the
25th to the 75th percentile, whiskers from the 5th to the 95th, one panel per
maneuver), and the metric against each swept parameter (every run a dot; the
median of bins of the parameter as a line and the 5-95 % band around it).
Every figure is a function returning a matplotlib ``Figure``;
``write_sweep_report`` saves them as PNG in ``DIR/plots`` and writes
``DIR/index.html`` with the summary and the same PNGs embedded, so the page
alone is the whole report (it opens offline). Every file is written to a
temporary name and renamed.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ehb.report_html import CSS  # noqa: E402
from ehb.sweep.spec import SweepSpec  # noqa: E402
from ehb.sweep.store import atomic_file, read_columns  # noqa: E402
from ehb.sweep.summary import KEY_METRICS, as_float, as_text  # noqa: E402

#: at most this many bins along a parameter (fewer for small sweeps: about 10 runs a bin)
MAX_BINS = 20


def _panels(n: int) -> tuple[Figure, list[Any]]:
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def plot_distribution(data: dict[str, np.ndarray], metric: str, controllers: list[str],
                      maneuvers: list[str]) -> Figure:
    """``metric`` per controller, one panel per maneuver (box 25-75 %, whiskers 5-95 %)."""
    fig, axes = _panels(len(maneuvers))
    y = data[metric]
    for ax, m in zip(axes, maneuvers, strict=True):
        groups = [y[(data["maneuver"] == m) & (data["controller"] == c) & np.isfinite(y)]
                  for c in controllers]
        if any(g.size for g in groups):
            ax.boxplot([g if g.size else [np.nan] for g in groups], whis=(5, 95),
                       showfliers=True, flierprops={"markersize": 2, "alpha": 0.4})
            ax.set_xticks(range(1, len(controllers) + 1), controllers, fontsize=8)
        else:
            ax.text(0.5, 0.5, "does not apply", ha="center", va="center",
                    transform=ax.transAxes, color="0.5")
        ax.set_title(m, fontsize=9)
        ax.set_ylabel(f"{metric} ({KEY_METRICS.get(metric, '-')})", fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{metric} per controller", fontsize=10)
    fig.tight_layout()
    return fig


def binned_band(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Bin centres, median and 5th/95th percentiles of ``y`` in bins of ``x``.

    Few distinct ``x`` values (``choice``, ``list``) give a bin each; otherwise
    bins of equal counts, about ten points each, at most ``MAX_BINS``.
    """
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size == 0:
        e = np.empty(0)
        return e, e, e, e
    distinct = np.unique(x)
    if distinct.size <= MAX_BINS:
        groups = [y[x == v] for v in distinct]
        centres = distinct
    else:
        n_bins = int(np.clip(x.size // 10, 2, MAX_BINS))
        edges = np.quantile(x, np.linspace(0.0, 1.0, n_bins + 1))
        j = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
        keep = [b for b in range(n_bins) if np.any(j == b)]
        groups = [y[j == b] for b in keep]
        centres = np.array([np.median(x[j == b]) for b in keep])
    q = np.array([np.percentile(g, [50, 5, 95]) for g in groups])
    return centres, q[:, 0], q[:, 1], q[:, 2]


def plot_against(data: dict[str, np.ndarray], metric: str, param: str, unit: str,
                 controllers: list[str], maneuvers: list[str]) -> Figure:
    """``metric`` against ``param``: every run, the binned median and the 5-95 % band."""
    fig, axes = _panels(len(maneuvers))
    y, x = data[metric], data[param]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, m in zip(axes, maneuvers, strict=True):
        any_point = False
        for i, c in enumerate(controllers):
            sel = (data["maneuver"] == m) & (data["controller"] == c) & np.isfinite(y)
            if not np.any(sel):
                continue
            any_point = True
            col = colors[i % len(colors)]
            ax.scatter(x[sel], y[sel], s=6, alpha=0.4, color=col, rasterized=True)
            xc, med, lo, hi = binned_band(x[sel], y[sel])
            ax.plot(xc, med, color=col, lw=1.6, label=f"{c} median")
            ax.fill_between(xc, lo, hi, color=col, alpha=0.15, lw=0)
        if not any_point:
            ax.text(0.5, 0.5, "does not apply", ha="center", va="center",
                    transform=ax.transAxes, color="0.5")
        else:
            ax.legend(fontsize=7, loc="best")
        ax.set_title(m, fontsize=9)
        ax.set_xlabel(f"{param} ({unit})", fontsize=8)
        ax.set_ylabel(f"{metric} ({KEY_METRICS.get(metric, '-')})", fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{metric} against {param} (band: 5-95 %)", fontsize=10)
    fig.tight_layout()
    return fig


def _save_png(fig: Figure, path: Path) -> bytes:
    """Write ``fig`` as PNG atomically, close it; the PNG's bytes."""
    try:
        with atomic_file(path) as tmp:
            fig.savefig(tmp, dpi=90, format="png")
            data = tmp.read_bytes()
    finally:
        plt.close(fig)
    return data


def load_plot_data(out: Path, spec: SweepSpec) -> dict[str, np.ndarray]:
    """The columns the figures need, of the runs that ran (``ok``)."""
    params = [a.info.name for a in spec.axes]
    table = read_columns(out, ["maneuver", "controller", "status", *params, *KEY_METRICS])
    ok = as_text(table, "status") == "ok"
    data = {k: as_text(table, k)[ok] for k in ("maneuver", "controller")}
    data.update({k: as_float(table, k)[ok] for k in (*params, *KEY_METRICS)})
    return data


def _fmt(v: Any) -> str:
    return "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))


def _summary_html(spec: SweepSpec, s: dict[str, Any]) -> str:
    head = ("<table><tr><th>runs</th><th>ok</th><th>failed</th><th>invalid sets</th>"
            "<th>wall time (s)</th><th>plant-s per s</th><th>workers</th></tr><tr>"
            + "".join(f"<td>{_fmt(s[k])}</td>" for k in ("runs", "ok", "failed", "invalid",
                                                         "wall_time_s", "plant_seconds_per_s",
                                                         "workers"))
            + "</tr></table>")
    axes = "".join(f"<tr><td><code>{html.escape(a.info.name)}</code></td>"
                   f"<td><code>{html.escape(a.dist.text)}</code></td>"
                   f"<td>{html.escape(a.info.unit)}</td></tr>" for a in spec.axes)
    spec_html = (f"<p>{spec.samples} samples ({spec.design}, seed {spec.seed}), maneuvers "
                 f"{html.escape(', '.join(spec.maneuvers))}, controllers "
                 f"{html.escape(', '.join(spec.controllers))}; spec {spec.fingerprint}.</p>"
                 + _calibration_html(spec)
                 + (f"<table><tr><th>parameter</th><th>distribution</th><th>unit</th></tr>"
                    f"{axes}</table>" if axes else ""))
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in [*s["notes"], *s["errors"]])
    rows = ["<tr><th>controller</th><th>maneuver</th><th>metric</th><th>n</th><th>p5</th>"
            "<th>p50</th><th>p95</th><th>max</th></tr>"]
    for c, by_m in s["metrics"].items():
        for m, by_k in by_m.items():
            for k, sp in by_k.items():
                rows.append(f"<tr><td>{html.escape(c)}</td><td>{html.escape(m)}</td>"
                            f"<td>{k}</td>" + "".join(f"<td>{_fmt(sp[q])}</td>" for q in
                                                      ("n", "p5", "p50", "p95", "max"))
                            + "</tr>")
    return (head + spec_html + (f"<ul>{notes}</ul>" if notes else "")
            + "<h2>Spread per controller and maneuver</h2><table>" + "".join(rows)
            + "</table>")


def _calibration_html(spec: SweepSpec) -> str:
    """Where the GPC's models came from: one calibration (``--models``) or each set's own."""
    m = spec.models
    if m is None:
        return "<p>GPC models: identified on each parameter set.</p>"
    design = ("" if m.design_path is None or m.design_sha256 is None else
              f", settings from <code>{html.escape(m.design_path)}</code> "
              f"(sha256 {m.design_sha256[:12]}...)")
    return (f"<p>GPC models: one calibration for every set, <code>"
            f"{html.escape(m.models_path)}</code> (sha256 {m.models_sha256[:12]}...){design}.</p>")


def write_sweep_report(out: Path, spec: SweepSpec, summary: dict[str, Any]) -> Path:
    """PNG figures in ``out/plots`` and ``out/index.html`` with them embedded."""
    data = load_plot_data(out, spec)
    ctrls, mans = list(spec.controllers), list(spec.maneuvers)
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>ehb sweep {spec.fingerprint}</title><style>{CSS}</style></head><body>",
             "<h1>ehb sweep</h1>", _summary_html(spec, summary)]
    for metric in KEY_METRICS:
        parts.append(f"<h2 id='{metric}'>{metric}</h2>")
        figs = [(f"{metric}-by-controller.png", plot_distribution(data, metric, ctrls, mans))]
        figs += [(f"{metric}-vs-{a.info.name}.png",
                  plot_against(data, metric, a.info.name, a.info.unit, ctrls, mans))
                 for a in spec.axes]
        for name, fig in figs:
            png = _save_png(fig, out / "plots" / name)
            src = "data:image/png;base64," + base64.b64encode(png).decode()
            parts.append(f"<figure><img src='{src}' alt='{html.escape(name)}'>"
                         f"<figcaption>plots/{html.escape(name)}</figcaption></figure>")
    parts.append("</body></html>")
    path = out / "index.html"
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(parts), encoding="utf-8")
    return path
