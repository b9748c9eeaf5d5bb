"""``ehb reproduce``: the report's files, numbers and claims, failure isolation, a browser look."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from ehb import __version__, reproduce
from ehb.cli import main
from ehb.experiments import gpc_figures
from ehb.io import jsonable
from ehb.params import PlantParams
from ehb.report_html import PAPER_SAYS, referenced_files

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert data[12:16] == b"IHDR", path
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--quiet", "--out", str(out)]) == 0
    return out


def test_every_figure_exists_and_is_a_png(quick_run: Path) -> None:
    results = json.loads((quick_run / "results.json").read_text())
    files = [f for e in results["experiments"].values() for f in e["files"]]
    for n in (5, 6, 7, 8, 10, 11, 13, 14, 15, 16, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27):
        assert f"fig{n}.png" in files
    assert "family.png" in files and "family-table.txt" in files
    for f in files:
        if not f.endswith(".png"):
            assert (quick_run / f).stat().st_size > 0, f
            continue
        w, h = _png_size(quick_run / f)
        assert w > 300 and h > 200


def test_results_hold_every_experiment_and_its_claims(quick_run: Path) -> None:
    results = json.loads((quick_run / "results.json").read_text())
    assert results["quick"] is True and results["ehb_version"] == __version__
    assert list(results["experiments"]) == list(reproduce.EXPERIMENTS)
    assert set(reproduce.EXPERIMENTS) == {"suite", "5", "10", "13", "16", "18", "20", "21",
                                          "22", "24", "family"}
    assert all("error" not in e for e in results["experiments"].values())
    # the flat list is each experiment's claims in order, tagged with its figure
    claims = results["claims"]
    assert claims == [{"figure": key, **c} for key, e in results["experiments"].items()
                      for c in e["claims"]]
    assert len(claims) >= 25
    assert len({c["name"] for c in claims}) == len(claims)
    for c in claims:
        assert set(c) == {"figure", "name", "paper", "measured", "passed"}
        assert isinstance(c["passed"], bool)
        assert c["measured"] is not None and c["paper"] and c["name"]
    keys = {"overshoot_mpa", "rise_time_s", "rms_error_mpa", "max_abs_error_mpa",
            "motor_starts", "valve_switches", "energy_j"}
    for maneuver, runs in results["experiments"]["suite"]["values"].items():
        for ctl in ("pid", "pid-dz", "gpc-dz"):
            assert keys <= set(runs[ctl]), (maneuver, ctl)


def test_index_references_only_existing_files(quick_run: Path) -> None:
    index = quick_run / "index.html"
    refs = referenced_files(index)
    assert "results.json" in refs and any(r.endswith(".png") for r in refs)
    for r in refs:
        assert (quick_run / r).exists(), r
    text = index.read_text()
    results = json.loads((quick_run / "results.json").read_text())
    claims = results["claims"]
    n_pass = sum(c["passed"] for c in claims)
    assert f"<h2>Claims: {n_pass} of {len(claims)} hold on our plant</h2>" in text
    for c in claims:
        # one row in the summary and one in the figure's own table, with its verdict
        row = re.compile(re.escape(f"<td>{html.escape(c['name'])}</td>"
                                   f"<td>{html.escape(str(c['paper']))}</td>")
                         + r"<td>[^<]*</td><td class='(pass|fail)'>(pass|FAIL)</td>")
        verdict = ("pass", "pass") if c["passed"] else ("fail", "FAIL")
        assert row.findall(text) == [verdict, verdict], c["name"]
    for key, entry in results["experiments"].items():
        assert f"<h2 id='exp-{key}'>{key}: {html.escape(entry['title'])}</h2>" in text
        assert html.escape(PAPER_SAYS[key]) in text
        for f in (f for f in entry["files"] if f.endswith(".png")):
            assert f"<img src='{html.escape(f)}'" in text


def test_results_hold_the_identified_models_next_to_the_paper(quick_run: Path) -> None:
    v = json.loads((quick_run / "results.json").read_text())["experiments"]["5"]["values"]
    p, r = v["pressurize"], v["depressurize"]
    # eq 17 as printed: A = 1 - 1.842 z^-1 + 0.8452 z^-2, B = 0.0466 + 0.0441 z^-1,
    # 5 samples of delay at 10 ms; its poles (roots of A) 0.9761 and 0.8659 and its
    # static gain B(1)/A(1) = 28.34 MPa per unit u
    assert v["paper_eq17"]["a"] == [-1.842, 0.8452] and v["paper_eq17"]["b"] == [0.0466, 0.0441]
    assert p["ts_s"] == 0.01 and p["delay_samples"] == 5
    np.testing.assert_allclose(p["poles"], [0.9761, 0.8659], atol=0.01)
    assert p["static_gain"] == pytest.approx(28.34, rel=0.10)
    # Figure 8: the identified model fits held-out records by 94.8 % on average
    assert p["fit_data"] == "validation" and p["fit_percent"] >= 94.8
    # eq 18: (1 - z^-1) ln y(k) = -1.1014e-1 uv(k-1) at 20 ms; release delay about 0.03 s
    assert r["ts_s"] == 0.02 and r["a"] == [-1.0]
    assert r["b"][0] == pytest.approx(-0.11014, rel=0.15)
    assert r["delay_s"] == pytest.approx(0.03, abs=0.01 + 1e-9)


def test_results_record_the_numbers_the_experiment_measured(quick_run: Path, tmp_path,
                                                            params: PlantParams) -> None:
    # Figure 20 run on its own gives what results.json holds for it (the figure is
    # deterministic: seeded noise, the same plant)
    recorded = json.loads((quick_run / "results.json").read_text())["experiments"]["20"]
    direct = json.loads(json.dumps(jsonable(gpc_figures.fig20(params, tmp_path,
                                                              quick=True).to_dict())))
    assert {k: recorded[k] for k in direct} == direct


def test_a_failing_experiment_loses_nothing_else(tmp_path, monkeypatch, capsys) -> None:
    def boom(params, out, quick):
        raise RuntimeError("the bench caught fire")

    monkeypatch.setitem(reproduce.EXPERIMENTS, "21", boom)
    rc = main(["reproduce", "--quick", "--figure", "20", "21", "--out", str(tmp_path)])
    assert rc == 1
    results = json.loads((tmp_path / "results.json").read_text())
    assert "the bench caught fire" in results["experiments"]["21"]["error"]
    assert "error" not in results["experiments"]["20"]
    assert (tmp_path / "fig20.png").exists()
    assert "the bench caught fire" in (tmp_path / "index.html").read_text()
    assert "failed experiments: 21" in capsys.readouterr().err


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_report_renders_in_a_browser(quick_run: Path) -> None:
    exe = _chromium()
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed: .ci/run must install it (apt-get install "
                        "-y chromium)")
        pytest.skip("chromium is not installed here (apt-get install -y chromium to run this)")
    shot = quick_run / "screenshot.png"
    with tempfile.TemporaryDirectory() as profile:
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu",
               "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
               "--window-size=1200,3000", f"--screenshot={shot}",
               (quick_run / "index.html").as_uri()]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    from matplotlib.image import imread

    img = imread(shot)[:, :, :3]
    assert img.shape[0] >= 2000
    # the plots' line colours (matplotlib's tab:blue and tab:orange) only come
    # from the rendered figures; the page's own text is black, green and red
    blue = np.all(np.abs(img - np.array([31, 119, 180]) / 255) < 0.08, axis=2)
    orange = np.all(np.abs(img - np.array([255, 127, 14]) / 255) < 0.08, axis=2)
    assert blue.sum() > 500 and orange.sum() > 200
    assert img.std() > 0.05                               # not a blank page
