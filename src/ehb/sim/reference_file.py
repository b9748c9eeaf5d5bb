"""A user's reference as a maneuver: ``ehb simulate --reference FILE.csv``.

Two kinds of file, told apart by their header:

* ``t,pressure_ref`` (s, MPa): the reference pressure itself, linear between
  rows (two rows at the same time make a jump), held at the first value before
  the first row and at the last after it; the wheel starts at rest at the first
  value (as ``slow-release`` starts at 7 MPa);
* ``t,pedal_travel_mm`` (s, mm): a recorded pedal. It goes through the pedal
  chain as the named pedal maneuvers do (angle sensor, Levant differentiator,
  eq 22; docs/model.md §19-20): between rows the travel moves along a
  half-cosine (:class:`~ehb.pedal.profiles.PedalProfile`).

``t_s`` and ``pressure_ref_mpa`` are accepted for ``t`` and ``pressure_ref``
(the names ``ehb simulate --out`` writes). The run lasts until the last row
unless ``duration_s`` says otherwise. Every problem is a ``ReferenceError``
naming the file, the line and the fix.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ehb.pedal.profiles import PedalProfile
from ehb.pedal.reference import GaussianMap
from ehb.sim.maneuvers import Maneuver

#: accepted column names (first canonical)
T_NAMES = ("t", "t_s")
PRESSURE_NAMES = ("pressure_ref", "pressure_ref_mpa")
PEDAL_NAMES = ("pedal_travel_mm",)
MAX_PRESSURE_MPA = 100.0      # as identification data: beyond it the unit is wrong
MAX_TRAVEL_MM = 25.0          # PedalProfile's range
MAX_DURATION_S = 3600.0       # as the named maneuvers


class ReferenceFileError(ValueError):
    """A reference file that cannot be used, with where and how to fix it."""


def _column(header: list[str], names: tuple[str, ...]) -> int | None:
    for n in names:
        if n in header:
            return header.index(n)
    return None


def _read_columns(path: Path) -> tuple[str, np.ndarray, np.ndarray]:
    """``(kind, t, value)`` with kind ``"pressure"`` or ``"pedal"``."""
    src = str(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except FileNotFoundError:
        raise ReferenceFileError(f"reference file {src} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReferenceFileError(f"reference file {src} cannot be read: {exc}") from None
    if not rows:
        raise ReferenceFileError(f"{src}: the file is empty; it needs a header line "
                                 "t,pressure_ref (s, MPa) or t,pedal_travel_mm (s, mm)")
    header = [h.strip() for h in rows[0]]
    it = _column(header, T_NAMES)
    ip, iq = _column(header, PRESSURE_NAMES), _column(header, PEDAL_NAMES)
    iv = ip if ip is not None else iq
    if it is None or iv is None or (ip is not None and iq is not None):
        what = "both a pressure and a pedal column" if ip is not None and iq is not None \
            else f"header {','.join(header)!r}"
        raise ReferenceFileError(f"{src}: {what}; the header must be t,pressure_ref (s, MPa) "
                                 "or t,pedal_travel_mm (s, mm)")
    kind = "pressure" if ip is not None else "pedal"
    data = rows[1:]
    if len(data) < 2:
        raise ReferenceFileError(f"{src}: {len(data)} data rows; a reference needs at least 2")
    t = np.empty(len(data))
    v = np.empty(len(data))
    for k, row in enumerate(data):
        line = k + 2
        if len(row) != len(header):
            raise ReferenceFileError(f"{src}: line {line} has {len(row)} fields, the header "
                                     f"{len(header)}")
        for arr, j in ((t, it), (v, iv)):
            cell = row[j].strip()
            try:
                arr[k] = float(cell)
            except ValueError:
                raise ReferenceFileError(f"{src}: line {line}, column {header[j]}: {cell!r} is "
                                         "not a number") from None
            if not math.isfinite(arr[k]):
                raise ReferenceFileError(f"{src}: line {line}, column {header[j]}: {cell!r} "
                                         "is not a finite number; remove or fill the gap")
    return kind, t, v


def _check(src: str, kind: str, t: np.ndarray, v: np.ndarray) -> None:
    if t[0] < 0:
        raise ReferenceFileError(f"{src}: line 2: time {t[0]!r} s is negative; times start "
                                 "at 0 or later")
    dt = np.diff(t)
    bad = np.flatnonzero(dt < 0)
    if kind == "pedal":                 # a foot cannot jump: times must increase
        bad = np.flatnonzero(dt <= 0)
    elif bad.size == 0:                 # a jump is two rows at one time, never three
        bad = np.flatnonzero((dt[:-1] == 0) & (dt[1:] == 0)) + 1
    if bad.size:
        k = int(bad[0]) + 1
        raise ReferenceFileError(f"{src}: time does not increase at line {k + 2} (t = "
                                 f"{t[k]!r} after {t[k - 1]!r}); sort the rows"
                                 + ("" if kind == "pedal" else
                                    " (two rows at one time make a jump, three are too many)"))
    if t[-1] > MAX_DURATION_S:
        raise ReferenceFileError(f"{src}: the reference runs to {t[-1]:g} s, beyond "
                                 f"{MAX_DURATION_S:g} s (time in ms? divide by 1000)")
    neg = np.flatnonzero(v < 0)
    if neg.size:
        col = "pressure_ref" if kind == "pressure" else "pedal_travel_mm"
        raise ReferenceFileError(f"{src}: line {int(neg[0]) + 2}, {col} = {v[neg[0]]!r} is "
                                 "negative; it must be >= 0")
    top = MAX_PRESSURE_MPA if kind == "pressure" else MAX_TRAVEL_MM
    over = np.flatnonzero(v > top)
    if over.size:
        hint = (" (in bar? divide by 10; in Pa? divide by 1e6)" if kind == "pressure"
                else " (travel of the master cylinder, not the pedal pad, in mm)")
        unit = "MPa" if kind == "pressure" else "mm"
        raise ReferenceFileError(f"{src}: line {int(over[0]) + 2}: {v[over[0]]!r} is beyond "
                                 f"{top:g} {unit}{hint}")


def read_reference(path: str | Path, duration_s: float | None = None) -> Maneuver:
    """The maneuver a reference file describes.

    Parameters
    ----------
    path : str or Path
        CSV with the header ``t,pressure_ref`` or ``t,pedal_travel_mm``.
    duration_s : float, optional
        Length of the run (default: the time of the last row).

    Raises
    ------
    ReferenceFileError
        For a missing or unreadable file, a wrong header, a bad cell, times
        that do not increase, or values out of range.
    """
    path = Path(path)
    src = str(path)
    kind, t, v = _read_columns(path)
    _check(src, kind, t, v)
    dur = float(t[-1]) if duration_s is None else float(duration_s)
    if not (math.isfinite(dur) and 0.0 < dur <= MAX_DURATION_S):
        raise ReferenceFileError(f"{src}: the run must last (0, {MAX_DURATION_S:g}] s, got "
                                 f"{dur!r} (the last row's time, or --duration)")
    name = f"file:{path.name}"
    if kind == "pressure":
        return Maneuver(name, t, v, dur, f"reference pressure from {path.name}",
                        initial_pressure_mpa=float(v[0]))
    profile = PedalProfile(t, v)
    grid = np.arange(0.0, dur + 1e-9, 0.01)
    ideal = GaussianMap()(profile.travel(grid))            # eq 22 of the true travel
    return Maneuver(name, grid, ideal, dur, f"recorded pedal travel from {path.name}",
                    initial_pressure_mpa=float(ideal[0]), pedal=profile)
