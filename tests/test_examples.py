"""Every script in ``examples/`` runs to completion and prints a sane result."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))

#: what each script must print (a regex with named groups) and the bounds on them
CHECKS: dict[str, list[tuple[str, dict[str, tuple[float, float]]]]] = {
    # bounds: the family's spread (README's family table: p95 overshoot of the shipped
    # gpc-dz 69 %, of gpc-dz designed per variant 28 %), and t90 at least the full-PWM one
    "one_calibration.py": [
        (r"gpc-dz, one calibration: 8 MPa step overshoot % median (?P<os>[\d.]+), worst "
         r"(?P<osw>[\d.]+); t90 / full-PWM t90 median (?P<t90>[\d.]+)",
         {"os": (0.0, 50.0), "osw": (0.0, 100.0), "t90": (0.99, 3.0)}),
        (r"gpc-dz, each unit its own: 8 MPa step overshoot % median (?P<os>[\d.]+).*"
         r"track RMS error MPa median (?P<rms>[\d.]+)",
         {"os": (0.0, 50.0), "rms": (0.0, 2.0)}),
        (r"pid-dz: 8 MPa step overshoot % median (?P<os>[\d.]+)", {"os": (0.0, 100.0)}),
    ],
    # bounds: the design keeps the tracking mode on this unit, which leaves the step as
    # it was and follows the sine better (docs/model.md §25; README's family table: p95
    # RMS on `sine` 0.52 -> 0.29 MPa over 50 such units)
    "follow_a_pedal.py": [
        (r"ehb design --predict --track: .*tracking mode (?P<n>\d+) steps",
         {"n": (10.0, 10.0)}),
        (r"step +--predict +RMS error after 1 s (?P<a>[\d.]+) MPa, overshoot (?P<oa>[\d.]+) %"
         r"(?s:.*)step +--predict --track +RMS error after 1 s (?P<b>[\d.]+) MPa, overshoot "
         r"(?P<ob>[\d.]+) %", {"a": (0.0, 0.3), "b": (0.0, 0.3), "oa": (0.0, 5.0),
                               "ob": (0.0, 5.0)}),
        (r"sine +--predict +RMS error after 1 s (?P<a>[\d.]+) MPa(?s:.*)sine +--predict --track "
         r"+RMS error after 1 s (?P<b>[\d.]+) MPa", {"a": (0.25, 1.0), "b": (0.0, 0.25)}),
    ],
    "user_plant.py": [
        (r"pressurising model: .*fit (?P<fit_p>[\d.]+) %.*fit (?P<fit_r>[\d.]+) %",
         {"fit_p": (80.0, 100.0), "fit_r": (80.0, 100.0)}),
        (r"step: overshoot (?P<os>[\d.]+) %, RMS error (?P<rms>[\d.]+) MPa",
         {"os": (0.0, 5.0), "rms": (0.0, 2.5)}),
        (r"track: overshoot (?P<os>[\d.]+) %, RMS error (?P<rms>[\d.]+) MPa",
         {"os": (0.0, 5.0), "rms": (0.0, 1.0)}),
    ],
}


def test_every_example_has_checks() -> None:
    assert SCRIPTS, "no examples found"
    assert sorted(CHECKS) == [p.name for p in SCRIPTS]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_runs(script: Path) -> None:
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=script.parent)
    assert proc.returncode == 0, proc.stderr
    for pattern, bounds in CHECKS.get(script.name, []):
        m = re.search(pattern, proc.stdout)
        assert m is not None, f"{script.name} printed no line matching {pattern!r}:\n{proc.stdout}"
        for name, (lo, hi) in bounds.items():
            assert lo <= float(m[name]) <= hi, f"{script.name}: {name} = {m[name]}"
