"""The paper's identification figures (5-8) on the virtual test bench.

* 5: open-loop responses to PWM steps of the motor and of the valve.
* 6: the Hammerstein maps u = f(v) from their initial slopes (eq 9).
* 7: the delay: one-step prediction error against the candidate delay, and the
  cross-correlation of the input and output increments.
* 8: the identified pressurising model against the measurement on held-out
  records; with the models next to eqs 17 and 18.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ehb.experiments.claims import Claim, Experiment
from ehb.ident import PAPER_EQ17, PAPER_EQ18_B, PAPER_EQ18_DELAY_S, PAPER_FIT_PERCENT
from ehb.ident.bench import BenchSettings, run_bench
from ehb.ident.hammerstein import find_steps
from ehb.ident.identify import identify_depressurize, identify_pressurize
from ehb.ident.report import plot_fit
from ehb.params import PlantParams


def fig5(params: PlantParams, out: Path, quick: bool = False) -> Experiment:
    """Figures 5-8: the bench experiments, maps, delay and fit."""
    from ehb.plot import plt, save

    exp = Experiment("5", "identification: step responses, input maps, delay and fit")
    ds = run_bench(params, BenchSettings(seed=0))
    press = identify_pressurize(ds)
    rel = identify_depressurize(ds)

    # Figure 5: responses to motor steps (a) and valve steps (b)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    n = round(1.0 / ds.dt_s)
    for k, level in find_steps(ds.motor_pwm, ds.valve_pwm, round(0.2 / ds.dt_s)):
        seg = slice(k, min(k + n, len(ds)))
        a.plot(ds.t[seg] - ds.t[k], ds.pressure[seg], lw=0.9, label=f"{level:.2f}",
               color=plt.cm.viridis(level))
    for k, level in find_steps(ds.valve_pwm, ds.motor_pwm, round(0.2 / ds.dt_s)):
        seg = slice(k - round(0.1 / ds.dt_s), min(k + n, len(ds)))
        b.plot(ds.t[seg] - ds.t[k], ds.pressure[seg], lw=0.9, label=f"{level:.2f}",
               color=plt.cm.viridis(level))
    a.set_title("Figure 5(a): motor PWM steps (cut at the 16 MPa bench limit)")
    b.set_title("Figure 5(b): valve PWM steps, motor stopped")
    for ax in (a, b):
        ax.set_xlabel("time from the step (s)")
        ax.set_ylabel("wheel pressure (MPa)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, ncol=2, title="PWM", title_fontsize=7)
    fig.tight_layout()
    exp.files.append(save(fig, out / "fig5.png").name)

    # Figure 6: the maps
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.0))
    v = np.linspace(0.0, 1.0, 201)
    for ax, res, title in ((a, press, "Figure 6(a): motor map"),
                           (b, rel, "Figure 6(b): valve map")):
        assert res.input_map is not None
        ax.plot(v, res.input_map(v), "r-", lw=1.5, label="piecewise-linear fit u = f(v)")
        ax.plot(res.input_map.v, res.input_map.u, "ko", ms=3, label="initial slopes (tests)")
        ax.plot(v, v, "k:", lw=0.8, label="u = v")
        ax.set_xlabel("applied PWM v (-)")
        ax.set_ylabel("linearised input u (-)")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    exp.files.append(save(fig, out / "fig6.png").name)

    # Figure 7: delay estimation
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.0))
    for res, lab in ((press, "pressurising, 10 ms"), (rel, "depressurising, 20 ms")):
        d = sorted(res.delay_errors)
        e = [res.delay_errors[k] for k in d]
        a.plot(np.array(d) * res.model.ts_s, np.array(e) / min(e), "o-", ms=3, label=lab)
        b.plot(np.arange(res.xcorr.size) * res.model.ts_s, res.xcorr, ".-", ms=3, label=lab)
    a.set_xlabel("candidate delay d Ts (s)")
    a.set_ylabel("one-step prediction RMS / its minimum")
    a.set_title("Figure 7(a): delay by the least prediction error")
    b.set_xlabel("lag (s)")
    b.set_ylabel("cross-correlation of increments")
    b.set_title("Figure 7(b): input-output cross-correlation")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    exp.files.append(save(fig, out / "fig7.png").name)

    exp.files.append(plot_fit(press, out / "fig8.png").name)

    m = press.model
    poles = sorted((float(p.real) for p in m.poles()), reverse=True)
    exp.values.update({
        "pressurize": press.to_dict(), "depressurize": rel.to_dict(),
        "paper_eq17": {"a": PAPER_EQ17.a.tolist(), "b": PAPER_EQ17.b.tolist(),
                       "delay_samples": 5, "poles": [0.9761, 0.8659], "static_gain": 28.34},
        "paper_eq18": {"b": [PAPER_EQ18_B], "delay_s": PAPER_EQ18_DELAY_S},
    })
    delay_rel = rel.model.delay_samples * rel.model.ts_s
    exp.claims += [
        Claim("eq 17 poles (within 0.01)", "0.976, 0.866", poles,
              abs(poles[0] - 0.976) < 0.01 and abs(poles[1] - 0.866) < 0.01),
        Claim("eq 17 static gain (within 10 %)", "28.3 MPa per unit u", m.static_gain(),
              abs(m.static_gain() / PAPER_EQ17.static_gain() - 1.0) < 0.10),
        Claim("pressurising delay", "0.05 s", m.delay_samples * m.ts_s,
              abs(m.delay_samples * m.ts_s - 0.05) < 1e-9),
        Claim("validation fit at least the paper's", f"{PAPER_FIT_PERCENT} %", press.fit_percent,
              press.fit_percent >= PAPER_FIT_PERCENT),
        Claim("eq 18 coefficient (within 15 %)", "-0.110 at 20 ms", float(rel.model.b[0]),
              abs(float(rel.model.b[0]) / PAPER_EQ18_B - 1.0) < 0.15),
        Claim("release delay (within 0.01 s)", "about 0.03 s", delay_rel,
              abs(delay_rel - PAPER_EQ18_DELAY_S) <= 0.01 + 1e-9),
    ]
    return exp


FIGURES = {"5": fig5}
ALIASES = {"6": "5", "7": "5", "8": "5"}
