"""``ehb reproduce``: the report's files, its claims, failure isolation, a browser look."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from ehb import reproduce
from ehb.cli import main
from ehb.report_html import referenced_files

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
    for f in files:
        w, h = _png_size(quick_run / f)
        assert w > 300 and h > 200


def test_results_hold_a_value_for_every_claim(quick_run: Path) -> None:
    results = json.loads((quick_run / "results.json").read_text())
    claims = results["claims"]
    assert len(claims) >= 25
    for c in claims:
        assert isinstance(c["passed"], bool)
        assert c["measured"] is not None and c["paper"] and c["name"]
    assert all("error" not in e for e in results["experiments"].values())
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
    assert "FAIL" in text or "pass" in text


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
