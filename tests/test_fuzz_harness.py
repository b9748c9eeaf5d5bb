"""The atheris harness of the record readers (fuzz/fuzz_readers.py), for a short budget.

The budget is a count of inputs (``-runs``) from a fixed seed, not a time, so
the test does the same work on a loaded machine. A longer run is documented in
the harness and in README.md ("Bad input, refused cleanly").
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

HARNESS = Path(__file__).resolve().parents[1] / "fuzz" / "fuzz_readers.py"


@pytest.mark.slow
def test_readers_survive_a_short_fuzzing_run(tmp_path) -> None:
    pytest.importorskip("atheris")
    findings = tmp_path / "findings"
    findings.mkdir()
    env = {**os.environ, "EHB_FUZZ_WORK": str(tmp_path)}
    run = subprocess.run([sys.executable, str(HARNESS), "-runs=400", "-seed=1",
                          f"-artifact_prefix={findings}/"], env=env, capture_output=True,
                         text=True, timeout=600)
    tail = run.stderr[-3000:]
    assert run.returncode == 0, tail
    # libFuzzer counts the seed corpus it replays into the total, and how many of the
    # seeds it re-runs varies (402 of 400 seen in CI): the budget is a floor, not a count.
    done = re.search(r"Done (\d+) runs", run.stderr)
    assert done is not None, tail
    assert int(done.group(1)) >= 400, tail
    assert list(findings.iterdir()) == []
