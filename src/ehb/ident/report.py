"""``ehb identify``: results as text, JSON and the paper's Figure 8 (and 5-7)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ehb.ident.identify import StageResult


def describe(res: StageResult) -> str:
    """A few lines a bench engineer reads: the model, delay and fit."""
    m = res.model
    lines = [f"{res.stage}: Ts = {m.ts_s:g} s, delay d = {m.delay_samples} "
             f"({m.delay_samples * m.ts_s:.3f} s), fit {res.fit_percent:.1f} % "
             f"({res.fit_data} data)"]
    if res.stage == "pressurize":
        a = " ".join(f"{c:+.4f} z^-{i + 1}" for i, c in enumerate(m.a))
        b = " ".join(f"{c:+.4f} z^-{i}" for i, c in enumerate(m.b))
        lines.append(f"  A(z^-1) = 1 {a}")
        lines.append(f"  B(z^-1) = {b}    (input u(k-1-d))")
        lines.append(f"  poles {', '.join(f'{p:.4f}' for p in m.poles())}, "
                     f"static gain {m.static_gain():.2f} MPa per unit u")
        g = res.output_map
        if g is not None:
            lines.append(f"  in z = g(y) = y + a psi (1 - exp(-y/psi)), a = {g.a:g}, "
                         f"psi = {g.psi_mpa:g} MPa (output map; fit without it "
                         f"{res.fit_percent_linear:.1f} %)")
        lines.append("  " + coast_line(res))
        lines.append("  " + sensor_line(res))
    else:
        lines.append(f"  (1 - z^-1) ln y(k) = {m.b[0]:+.5f} uv(k-1-d)")
    return "\n".join(lines)


def coast_line(res: StageResult) -> str:
    """What the record's motor stops say of the coast (docs/model.md §28)."""
    c = res.coast
    if c is None:
        return ("coast after a stop: not measured (the record needs at least 3 motor stops "
                "followed by a rest with valve 6 closed, whose coasts the model holds within "
                "a factor 3; the coast stop needs them)")
    line = (f"coast after a stop: {c.gain:.3f} of the model's (least squares over {c.stops} "
            f"stops, each {c.ratio_min:.2f}-{c.ratio_max:.2f})")
    if c.schedule_end_mpa:
        line += (f"; scheduled on the predicted end, {c.schedule_gain[0]:.2f} at "
                 f"{c.schedule_end_mpa[0]:.1f} MPa to {c.schedule_gain[-1]:.2f} at "
                 f"{c.schedule_end_mpa[-1]:.1f} MPa ({len(c.schedule_end_mpa)} knots)")
    elif c.schedule_refused == "range":
        line += ("; no schedule: the gain curve fitted to the stops leaves (0, 3] at a "
                 "knot (a low end this steep turns it negative, docs/model.md §28), so the "
                 "full rise stops on the one gain")
    else:
        line += ("; no schedule (the stops do not span the predicted ends: record the "
                 "bench plan's coast runs, docs/model.md §12; on the virtual bench "
                 "--coast-runs)")
    return line


def sensor_line(res: StageResult) -> str:
    """What the record's first rest says of the pressure sensor (docs/model.md §29)."""
    z = res.sensor_zero
    if z is None:
        return ("sensor at rest: not measured (the record does not start with at least "
                "0.1 s at rest, or reads pressure there)")
    if z.zero_mpa == 0.0 and z.noise_mpa == 0.0:
        return (f"sensor at rest: all {z.samples} readings are 0. It clips at 0, so neither "
                "a zero below 0 nor its noise shows here: check the zero against a "
                "reference gauge")
    use = ("subtracted by the controllers" if z.correction_mpa != 0.0
           else "inside the noise, not subtracted")
    return (f"sensor at rest: zero {z.zero_mpa:+.4f} MPa ({use}), noise {z.noise_mpa:.4f} "
            f"MPa, {z.samples} readings")


def plot_fit(res: StageResult, path: str | Path) -> Path:
    """Measured and model pressure on the validation records (Figure 8)."""
    from ehb.plot import plt, save

    fig, ax = plt.subplots(figsize=(9, 4.2))
    t0 = 0.0
    ts = res.model.ts_s
    for j, i in enumerate(res.validation):
        u, y = res.records[i]
        ysim = res.simulate(u, y[0])
        t = t0 + np.arange(y.size) * ts
        ax.plot(t, y, color="0.5", lw=1.0, label="measured" if j == 0 else None)
        ax.plot(t, ysim, "r--", lw=1.2, label="identified model" if j == 0 else None)
        t0 = t[-1] + 5 * ts
    ax.set_xlabel("time within the validation records (s)")
    ax.set_ylabel("wheel pressure (MPa)")
    ax.set_title(f"{res.stage} model vs measurement: fit {res.fit_percent:.1f} % "
                 f"({res.fit_data} data)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return save(fig, path)

