"""``index.html``: the reproduction report a reviewer reads, built from the run.

Everything in it comes from ``results.json`` of the same run: each figure with
what the paper reports for it, what we measured, and the claims with a pass or
fail computed by the experiment. Images are the PNG files beside it, so the
folder opens offline as it is.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

from ehb.io import write_text

#: what the paper reports for each experiment (Xiong et al. 2018, by figure), shown beside ours
PAPER_SAYS = {
    "suite": "Not a figure of the paper: every maneuver with PID, PID with dead zone and "
             "GPC with dead zone, as a baseline for the figures below.",
    "family": "Not a figure of the paper: the paper's workflow (bench record, "
              "identification, GPC design, run) on units it was not designed on, held-out "
              "variants of the 'wide' plant family, against the GPC as shipped, the PID and a "
              "full-power relay (bench/family.py runs 50 variants; docs/family-bench.md).",
    "5": "Figures 5-8: PWM below about 0.3 moves no fluid; the valve has a dead zone and a "
         "saturation; delays about 0.05 s (pressurising) and 0.03 s (releasing); eq 17 "
         "A = 1 - 1.842 z^-1 + 0.8452 z^-2, B = 0.0466 + 0.0441 z^-1 at 10 ms; eq 18 "
         "(1 - z^-1) ln y = -0.110 uv at 20 ms; average fit 94.8 %.",
    "10": "Figure 10: the PFS, three springs sized from the VBB depressing F-D curve (eq 20), "
          "gives a similar pedal feel, friction makes the test forces slightly larger. Figure "
          "11: the VBB P-D curves of slow and fast depression are almost identical.",
    "13": "Figures 13-15: the LD lags less than a well-tuned Kalman filter and its derivative "
          "is usable; the raw difference has about 20 mm/s of noise; in a fast apply the LD "
          "passes 10 mm/s 0.1 s after the pedal starts (0.7 -> 0.8 s).",
    "16": "Figure 16: with brake assist the EHB pressure passes the EHB without BA at 0.84 s "
          "and the vacuum booster at 0.88 s (pedal from 0.7 s).",
    "18": "Figures 18-19: Np = 1 overshoots about 2 MPa; Np = 20, 30 negligible overshoot but "
          "slower; larger Np, less overshoot; the motor runs near u = 1 while rising.",
    "20": "Figure 20: larger Nu is more flexible but less stable; chosen Np = 8, Nu = 2.",
    "21": "Figure 21: releasing with the motor stopped, Np close to the delay is the fastest; "
          "larger Np is slower with more on-off operation.",
    "22": "Figures 22-23: GPC with dead zone has fewer start-stops and less overshoot than "
          "PID with and without it; without the dead zone the GPC runs the motor constantly.",
    "24": "Figures 24-27: PID shows positive and negative overshoots and pressure vibration; "
          "GPC with dead zone nearly no overshoot, step-shaped pressure, actuators idle for "
          "long stretches, the motor never starts during release.",
}

CSS = """
body{font-family:system-ui,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1100px;
color:#222;line-height:1.4}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.25em .6em;vertical-align:top;text-align:left}
th{background:#f2f2f2} .pass{color:#0a0;font-weight:bold} .fail{color:#c00;font-weight:bold}
img{max-width:100%;border:1px solid #ddd;margin:.4em 0} .paper{background:#f8f8f0;padding:.5em}
.error{background:#fee;padding:.5em;white-space:pre-wrap;font-family:monospace;font-size:.8em}
code{font-size:.9em}
"""


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    return "null" if v is None else str(v)


def _claims_table(claims: list[dict[str, Any]]) -> str:
    rows = ["<tr><th>figure</th><th>claim</th><th>paper</th><th>measured</th><th>verdict</th>"
            "</tr>"]
    for c in claims:
        cls, word = ("pass", "pass") if c["passed"] else ("fail", "FAIL")
        rows.append(f"<tr><td>{html.escape(str(c['figure']))}</td><td>{html.escape(c['name'])}"
                    f"</td><td>{html.escape(str(c['paper']))}</td>"
                    f"<td>{html.escape(_fmt(c['measured']))}</td><td class='{cls}'>{word}</td>"
                    "</tr>")
    return "<table>" + "".join(rows) + "</table>"


def _models_table(entry: dict[str, Any]) -> str:
    v = entry.get("values", {})
    if "pressurize" not in v:
        return ""
    p, r = v["pressurize"], v["depressurize"]
    e17, e18 = v["paper_eq17"], v["paper_eq18"]
    rows = [
        ("eq 17 a (A after the leading 1)", _fmt(e17["a"]), _fmt(p["a"])),
        ("eq 17 b (B after the delay)", _fmt(e17["b"]), _fmt(p["b"])),
        ("eq 17 delay d (10 ms)", "5", str(p["delay_samples"])),
        ("eq 17 poles", _fmt(e17["poles"]), _fmt(p["poles"])),
        ("eq 17 static gain (MPa per unit u)", _fmt(e17["static_gain"]), _fmt(p["static_gain"])),
        ("fit on held-out records (%)", "94.8", _fmt(p["fit_percent"])),
        ("eq 18 b (20 ms)", _fmt(e18["b"]), _fmt(r["b"])),
        ("eq 18 delay (s)", _fmt(e18["delay_s"]), _fmt(r["delay_s"])),
    ]
    body = "".join(f"<tr><td>{a}</td><td>{b}</td><td>{c}</td></tr>" for a, b, c in rows)
    return ("<h3>Identified models next to eqs 17-18</h3><table><tr><th>quantity</th>"
            f"<th>paper</th><th>identified on our plant</th></tr>{body}</table>")


def _values_table(values: dict[str, Any]) -> str:
    rows = []
    pre = ""
    for k, v in values.items():
        if k in ("pressurize", "depressurize", "paper_eq17", "paper_eq18"):
            continue
        if k == "table" and isinstance(v, str):        # a text table, shown as it is
            pre = f"<pre>{html.escape(v)}</pre>"
            continue
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
            for kk, vv in v.items():
                keep = {m: vv[m] for m in ("overshoot_mpa", "t90_s", "rms_error_mpa",
                                           "motor_starts", "valve_switches", "energy_j",
                                           "actuator_starts", "max_excess_mpa",
                                           "t90_fall_s") if m in vv}
                rows.append((f"{k} / {kk}", _fmt(keep)))
        else:
            rows.append((k, _fmt(v)))
    body = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td></tr>"
                   for a, b in rows)
    return (f"{pre}<details><summary>measured numbers</summary><table>{body}</table>"
            "</details>")


def write_report(out: Path, results: dict[str, Any]) -> Path:
    """Write ``index.html`` into ``out`` from the run's ``results``."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>ehb reproduction report</title><style>{CSS}</style></head><body>",
             "<h1>Xiong et al. (2018) reproduced on the ehb plant</h1>",
             f"<p>ehb {html.escape(str(results.get('ehb_version')))}; "
             f"{'quick run' if results.get('quick') else 'full run'}; "
             f"{results.get('wall_time_s', 0.0):.1f} s. Every number below is measured in "
             "this run; the verdicts are computed from it (<a href='results.json'>"
             "results.json</a>).</p>"]
    claims = results.get("claims", [])
    n_pass = sum(1 for c in claims if c["passed"])
    parts.append(f"<h2>Claims: {n_pass} of {len(claims)} hold on our plant</h2>")
    parts.append(_claims_table(claims))
    failed = [k for k, e in results["experiments"].items() if "error" in e]
    if failed:
        parts.append("<h2>Experiments that failed to run</h2>")
        for k in failed:
            parts.append(f"<p>{html.escape(k)}:</p><div class='error'>"
                         f"{html.escape(results['experiments'][k]['error'])}</div>")
    for key, entry in results["experiments"].items():
        title = entry.get("title", key)
        parts.append(f"<h2 id='exp-{html.escape(key)}'>{html.escape(key)}: "
                     f"{html.escape(title)}</h2>")
        parts.append(f"<div class='paper'><b>The paper:</b> "
                     f"{html.escape(PAPER_SAYS.get(key, ''))}</div>")
        if "error" in entry:
            parts.append(f"<div class='error'>{html.escape(entry['error'])}</div>")
            continue
        parts.append(_models_table(entry))
        own = [c for c in claims if c["figure"] == key]
        if own:
            parts.append(_claims_table(own))
        for f in entry.get("files", []):
            if f.endswith(".png"):
                parts.append(f"<figure><img src='{html.escape(f)}' alt='{html.escape(f)}'>"
                             f"<figcaption>{html.escape(f)}</figcaption></figure>")
        parts.append(_values_table(entry.get("values", {})))
    parts.append("</body></html>")
    return write_text(out / "index.html", "\n".join(parts))


def referenced_files(index_html: Path) -> list[str]:
    """Relative files an ``index.html`` refers to (for checks)."""
    import re

    text = index_html.read_text(encoding="utf-8")
    return sorted(set(re.findall(r"(?:src|href)='([^'#:]+)'", text)))

