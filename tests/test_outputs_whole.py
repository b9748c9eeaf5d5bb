"""Nothing written half, nothing stale: atomic files, run folders replaced whole, Ctrl-C.

Every file ehb writes goes to a unique temporary name and is renamed into
place (``ehb.io.atomic_path``); ``ehb reproduce`` builds its run in a hidden
sibling folder that replaces ``--out`` as a whole (``ehb.runfolder``). The
kill test stops ``ehb reproduce --quick`` with SIGKILL once its 1st, 4th and
9th file (CSV or PNG) is in place (counted in the build folder, not timed),
and then parses every file under a final name.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from ehb.cli import main
from ehb.io import TMP_MARK, atomic_path, write_csv, write_json
from ehb.runfolder import MARKER, remove_stale, run_folder

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _finals(folder: Path) -> list[Path]:
    """Files under their final names (not a temporary name of ehb.io)."""
    return [p for p in folder.rglob("*") if p.is_file() and TMP_MARK not in p.name]


def check_whole(path: Path) -> None:
    """Parse ``path`` by its suffix; a truncated file fails."""
    data = path.read_bytes()
    suffix = path.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        assert data[:8] == PNG_MAGIC, path
        with Image.open(path) as im:
            im.load()                      # decodes every row: a cut file raises
        assert data.endswith(b"IEND\xaeB`\x82"), path
    elif suffix == ".json":
        json.loads(data)
    elif suffix == ".html":
        text = data.decode("utf-8")
        HTMLParser().feed(text)
        assert text.rstrip().endswith("</html>"), path
    elif suffix == ".csv":
        lines = data.decode("utf-8").splitlines()
        assert data.endswith(b"\n") and lines, path
        width = lines[0].count(",")
        assert all(line.count(",") == width for line in lines), path


def test_atomic_path_keeps_the_old_file_when_the_write_fails(tmp_path) -> None:
    target = tmp_path / "metrics.json"
    write_json(target, {"old": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text('{"new": ')
        raise RuntimeError("killed halfway")
    assert json.loads(target.read_text()) == {"old": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_atomic_path_names_are_unique_and_keep_the_suffix(tmp_path) -> None:
    with atomic_path(tmp_path / "a.png") as t1, atomic_path(tmp_path / "a.png") as t2:
        assert t1 != t2 and t1.suffix == t2.suffix == ".png"
        assert TMP_MARK in t1.name and t1.parent == tmp_path
        t1.write_bytes(b"1")
        t2.write_bytes(b"2")
    assert (tmp_path / "a.png").read_bytes() == b"1"      # the last rename wins
    write_csv(tmp_path / "c.csv", {"t_s": np.arange(3.0)})
    check_whole(tmp_path / "c.csv")


def test_run_folder_replaces_an_earlier_run_as_a_whole(tmp_path) -> None:
    out = tmp_path / "results"
    with run_folder(out) as build:
        (build / "fig5.png").write_bytes(b"first")
        (build / "old-only.csv").write_text("x\n")
    assert (out / MARKER).exists()
    with run_folder(out) as build:
        (build / "fig5.png").write_bytes(b"second")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "fig5.png"]
    assert (out / "fig5.png").read_bytes() == b"second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]   # no sibling left


def test_run_folder_interrupted_leaves_the_earlier_run(tmp_path) -> None:
    out = tmp_path / "results"
    with run_folder(out) as build:
        (build / "index.html").write_text("<html>first</html>")
    with pytest.raises(KeyboardInterrupt), run_folder(out) as build:
        (build / "fig5.png").write_bytes(b"half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "index.html"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def test_reproduce_refuses_a_foreign_folder_without_force(tmp_path, capsys) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    assert main(["reproduce", "--quick", "--quiet", "--figure", "5", "--out", str(mine)]) == 2
    err = capsys.readouterr().err.strip()
    assert "not an ehb run" in err and "--force" in err and len(err.splitlines()) == 1
    assert (mine / "thesis.tex").read_text() == "precious"


def test_ctrl_c_ends_with_one_line_and_130(tmp_path, capsys, monkeypatch) -> None:
    import ehb.reproduce

    out = tmp_path / "results"
    with run_folder(out) as build:
        (build / "results.json").write_text('{"ehb_version": "earlier"}')

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setitem(ehb.reproduce.EXPERIMENTS, "5", interrupted)
    assert main(["reproduce", "--quick", "--quiet", "--figure", "5", "--out", str(out)]) == 130
    assert capsys.readouterr().err.strip() == "ehb: interrupted"
    assert json.loads((out / "results.json").read_text()) == {"ehb_version": "earlier"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


def _spawn(out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "ehb.cli", "reproduce", "--quick", "--quiet",
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _builds(out: Path) -> list[Path]:
    return [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


def _files_built(out: Path) -> int:
    return sum(len(_finals(b)) for b in _builds(out))


@pytest.mark.slow
def test_sigkill_leaves_no_truncated_file_under_a_final_name(tmp_path) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "results.json").write_text('{"ehb_version": "0.0", "experiments": {}}')
    (out / "index.html").write_text("<html><body>the earlier run</body></html>")
    earlier = {p.name: p.read_bytes() for p in out.iterdir()}
    for n_files in (1, 4, 9):
        remove_stale(out)                 # what the last killed run left: its process is gone
        assert _builds(out) == []
        proc = _spawn(out)
        try:
            deadline = time.monotonic() + 600        # a hang guard, not what is tested
            while _files_built(out) < n_files:
                assert proc.poll() is None, "reproduce ended before the kill point"
                assert time.monotonic() < deadline
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGKILL)
        finally:
            proc.kill()
            proc.wait()
        # the earlier run is untouched: no new figure beside the old index and results
        assert {p.name: p.read_bytes() for p in out.iterdir()} == earlier
        for build in _builds(out):
            finals = _finals(build)
            assert len(finals) >= n_files
            for p in finals:
                check_whole(p)
    # the next run removes what the killed ones left and replaces the earlier run
    assert main(["reproduce", "--quick", "--quiet", "--figure", "18", "--out", str(out)]) == 0
    assert _builds(out) == []
    assert json.loads((out / "results.json").read_text())["ehb_version"] != "0.0"
    for p in _finals(out):
        check_whole(p)


@pytest.mark.slow
def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_on_the_bench_unit_flushes_its_log(tmp_path) -> None:
    # the unit alone on the machine-local bus (nobody commands it; it sends one status
    # frame a tick): Ctrl-C once its log is on disk and it has provably ticked past it
    import can

    log = tmp_path / "unit.mf4"
    channel = f"ctrl-c-{uuid.uuid4().hex[:8]}"
    spy = can.Bus(interface="ehb_local", channel=channel)
    # Ctrl-C as a terminal sends it: SIGINT at its default in the child, whatever this
    # process inherited (a job started with '&' from a script has SIGINT ignored, and a
    # Python started with SIGINT ignored never raises KeyboardInterrupt)
    proc = subprocess.Popen([sys.executable, "-m", "ehb.cli", "rcp", "plant", "--interface",
                             "ehb_local", "--channel", channel, "--log", str(log)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=_sigint_default)
    try:
        deadline = time.monotonic() + 300            # a hang guard, not what is tested
        while not log.exists():
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline
            time.sleep(0.02)
        from asammdf import MDF

        with MDF(str(log)) as mdf:
            n_before = mdf.get("status").samples.size
        while spy.recv(timeout=0.0) is not None:     # frames sent before that read
            pass
        # 51 status frames sent after the read: the unit has logged >= 50 more rows,
        # which are in memory and perhaps not yet in the file
        seen = 0
        while seen < 51:
            assert time.monotonic() < deadline and proc.poll() is None
            seen += spy.recv(timeout=1.0) is not None
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
        proc.wait()
        spy.shutdown()
    assert proc.returncode == 130
    assert err.decode().strip().splitlines()[-1] == "ehb: interrupted"
    with MDF(str(log)) as mdf:
        n_after = mdf.get("status").samples.size
    assert n_before > 0 and n_after >= n_before + 50, (n_before, n_after)   # all rows flushed
