"""Identification data: one record of time, both PWM commands and wheel pressure.

Readers for what benches record:

* CSV with a header holding ``t``, ``motor_pwm``, ``valve_pwm``, ``pressure``
  (or the unit-suffixed names ``t_s``, ``pressure_mpa`` that ``ehb`` writes);
  time in s, PWM as duty in [0, 1], pressure in MPa;
* ASAM MDF4 (``.mf4``, through asammdf), as dSPACE ControlDesk and Vector
  CANape record; channels named as above, or mapped with ``--map``;
* MATLAB ``.mat``: v5 through scipy, v7.3 (HDF5) through h5py; plain variables,
  or a ControlDesk-style recording struct with ``X(1).Data`` the time and
  ``Y(k).Name`` / ``Y(k).Data`` the signals (``ehb.ident.matread``).

Every problem is reported as a ``DataError`` naming the file, the line or
channel, and the fix.
"""

from __future__ import annotations

import gc
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SIGNALS = ("t", "motor_pwm", "valve_pwm", "pressure")
#: accepted column names per signal (the first is canonical)
ALIASES = {
    "t": ("t", "t_s", "time", "time_s"),
    "motor_pwm": ("motor_pwm",),
    "valve_pwm": ("valve_pwm",),
    "pressure": ("pressure", "pressure_mpa", "pressure_measured_mpa"),
}


#: readings below minus this are refused: sensor noise around zero (10x the default
#: 0.02 MPa noise) is kept as it is, a real offset or a wrong zero is not
NEGATIVE_TOLERANCE_MPA = 0.2


class DataError(ValueError):
    """A data file that cannot be used, with where and how to fix it."""


@dataclass(frozen=True)
class Dataset:
    """A uniformly sampled record. Pressure in MPa, PWM duties, time in s."""

    t: np.ndarray
    motor_pwm: np.ndarray
    valve_pwm: np.ndarray
    pressure: np.ndarray
    source: str = "<memory>"

    @property
    def dt_s(self) -> float:
        return float(np.median(np.diff(self.t)))

    def __len__(self) -> int:
        return int(self.t.size)

    def _where(self, k: int) -> str:
        line = f", line {k + 2}" if self.source.lower().endswith(".csv") else ""
        return f"sample {k}{line}"

    def validate(self, rel_jitter: float = 0.01, max_pressure_mpa: float = 100.0) -> Dataset:
        """Check the record; raise ``DataError`` naming the problem and its fix."""
        src = self.source
        n = self.t.size
        if n < 10:
            raise DataError(f"{src}: only {n} samples; identification needs a record of at "
                            "least 10 samples (record longer)")
        for name in SIGNALS:
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise DataError(f"{src}: signal {name} has {arr.size} samples, t has {n}")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DataError(f"{src}: signal {name} is not a finite number at "
                                f"{self._where(int(bad[0]))}; remove or fill the gap")
        dt = np.diff(self.t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise DataError(f"{src}: time does not increase at {self._where(k)} "
                            f"(t = {float(self.t[k])!r} after {float(self.t[k - 1])!r}); sort "
                            "the record or remove repeated samples")
        med = float(np.median(dt))
        jit = np.flatnonzero(np.abs(dt - med) > rel_jitter * med)
        if jit.size:
            raise DataError(f"{src}: irregular sampling at {self._where(int(jit[0]) + 1)}: step "
                            f"{dt[jit[0]]:.6g} s against the usual {med:.6g} s; resample the "
                            "record to a fixed rate first")
        for name in ("motor_pwm", "valve_pwm"):
            arr = getattr(self, name)
            if np.any(arr < 0) or np.any(arr > 1):
                k = int(np.flatnonzero((arr < 0) | (arr > 1))[0])
                hint = " (in percent? divide by 100)" if np.nanmax(arr) <= 100 else ""
                raise DataError(f"{src}: {name} = {float(arr[k])!r} at {self._where(k)} is "
                                f"outside [0, 1]: PWM must be a duty fraction{hint}")
        neg = np.flatnonzero(self.pressure < -NEGATIVE_TOLERANCE_MPA)
        if neg.size:
            k = int(neg[0])
            raise DataError(f"{src}: pressure {float(self.pressure[k]):.4g} MPa at "
                            f"{self._where(k)} is negative ({neg.size} of {n} samples below "
                            f"-{NEGATIVE_TOLERANCE_MPA:g} MPa); a wheel pressure cannot be: "
                            "correct the sensor's offset or zero before identifying")
        pmax = float(np.max(np.abs(self.pressure)))
        if pmax > max_pressure_mpa:
            hint = " (in Pa? divide by 1e6; in bar? divide by 10)"
            raise DataError(f"{src}: pressure reaches {pmax:.6g}, beyond {max_pressure_mpa:g} "
                            f"MPa: pressure must be in MPa{hint}")
        return self

    def resample(self, ts_s: float) -> Dataset:
        """Down-sample to ``ts_s`` (a whole multiple of ``dt_s``).

        PWM commands are taken at the new sample instants (they are held between
        controller ticks); the pressure is the mean of the ``ts/dt`` samples
        centred on each instant, the oversampling average of a bench DAQ, which
        lowers sensor noise without shifting the signal in time.
        """
        n = ts_s / self.dt_s
        m = round(n)
        if m < 1 or abs(n - m) > 1e-6 * n:
            raise DataError(f"{self.source}: sample time {ts_s:g} s is not a whole multiple of "
                            f"the record's {self.dt_s:g} s")
        if m == 1:
            return self
        idx = np.arange(0, self.t.size - m + 1, m)
        half = m // 2
        pad = np.concatenate([np.full(half, self.pressure[0]), self.pressure,
                              np.full(m, self.pressure[-1])])
        csum = np.concatenate([[0.0], np.cumsum(pad)])
        p = (csum[idx + m] - csum[idx]) / m
        return Dataset(self.t[idx], self.motor_pwm[idx], self.valve_pwm[idx], p, self.source)


def _pick(columns: dict[str, np.ndarray], mapping: dict[str, str], src: str) -> Dataset:
    got: dict[str, np.ndarray] = {}
    for sig in SIGNALS:
        names = (mapping[sig],) if sig in mapping else ALIASES[sig]
        for name in names:
            if name in columns:
                got[sig] = np.asarray(columns[name], dtype=float).ravel()
                break
        else:
            raise DataError(
                f"{src}: no channel {' or '.join(repr(n) for n in names)} for {sig}; "
                f"found {', '.join(sorted(columns)) or 'none'}; name it with --map "
                f"{sig}=CHANNEL")
    return Dataset(got["t"], got["motor_pwm"], got["valve_pwm"], got["pressure"], src)


def read_csv(path: Path, mapping: dict[str, str], progress: bool = False) -> Dataset:
    """A CSV record, read in chunks (``ehb.ident.csvread``)."""
    from ehb.ident.csvread import read_csv_columns

    return _pick(read_csv_columns(path, progress=progress), mapping, str(path))


def read_mf4(path: Path, mapping: dict[str, str]) -> Dataset:
    from asammdf import MDF

    src = str(path)
    # asammdf copies an unfinalised file into its temporary folder and leaves the copy
    # behind when the file then fails to parse; a folder of our own is removed either way
    try:
        folder = tempfile.TemporaryDirectory(prefix="ehb-mdf-", ignore_cleanup_errors=True)
    except OSError as exc:
        raise DataError(f"{src}: cannot make a temporary folder in {tempfile.gettempdir()} to "
                        f"read it ({exc.strerror or exc}); set TMPDIR to a writable folder"
                        ) from None
    with folder as scratch:
        problem: str | None = None
        # the half-built reader of a file that failed to parse closes itself when freed
        # and raises there on attributes it never set: nothing to show the user (the
        # hook is the process's: one reader at a time swaps it)
        with _HOOK_LOCK:
            hook = sys.unraisablehook
            sys.unraisablehook = _quiet_mdf_cleanup(hook)
            try:
                try:
                    mdf = MDF(str(path), temporary_folder=scratch)
                except Exception as exc:
                    problem = str(exc) or type(exc).__name__
                if problem is not None:
                    gc.collect()
            finally:
                sys.unraisablehook = hook
        if problem is not None:
            raise DataError(f"{src}: not a readable MDF file ({problem})")
        return _read_mdf_channels(mdf, mapping, src)


#: held while ``read_mf4`` swaps the process's unraisable hook
_HOOK_LOCK = threading.Lock()


def _quiet_mdf_cleanup(hook: Any) -> Any:
    def quiet(unraisable: Any) -> None:
        if not getattr(unraisable.object, "__qualname__", "").startswith("MDF4."):
            hook(unraisable)
    return quiet


def _read_mdf_channels(mdf: Any, mapping: dict[str, str], src: str) -> Dataset:
    try:
        names = set(mdf.channels_db)
        cols: dict[str, np.ndarray] = {}
        t_ref: np.ndarray | None = None
        for sig in ("motor_pwm", "valve_pwm", "pressure"):
            cands = (mapping[sig],) if sig in mapping else ALIASES[sig]
            for c in cands:
                if c in names:
                    groups = sorted({g for g, _ in mdf.channels_db[c]})
                    if len(groups) > 1:
                        raise DataError(f"{src}: channel {c!r} is in {len(groups)} channel "
                                        f"groups ({', '.join(map(str, groups))}), so which "
                                        "one is meant is unclear; export one group, or "
                                        "rename the copies")
                    s = mdf.get(c)
                    if s.samples.dtype.kind not in "fiub":
                        raise DataError(f"{src}: channel {c!r} holds text "
                                        f"({s.samples.dtype}), not numbers; map a numeric "
                                        f"channel with --map {sig}=CHANNEL")
                    cols[c] = np.asarray(s.samples, dtype=float)
                    if t_ref is None:
                        t_ref = np.asarray(s.timestamps, dtype=float)
                    elif s.timestamps.size != t_ref.size or not np.allclose(s.timestamps, t_ref):
                        raise DataError(f"{src}: channel {c} is sampled on other instants "
                                        "than the first; record all on one raster")
                    break
        if t_ref is not None:
            cols[mapping.get("t", "t")] = t_ref
    finally:
        mdf.close()
    return _pick(cols, mapping, src)


def read_mat(path: Path, mapping: dict[str, str]) -> Dataset:
    """A MATLAB record (``ehb.ident.matread``)."""
    from ehb.ident.matread import read_mat_columns

    return _pick(read_mat_columns(path), mapping, str(path))


def read_dataset(path: str | Path, mapping: dict[str, str] | None = None,
                 progress: bool = False) -> Dataset:
    """Read and validate a CSV, MF4 or MAT record; ``mapping`` maps signal -> channel.

    ``progress`` shows a progress bar while a large CSV is read (on a terminal).
    """
    path = Path(path)
    mapping = dict(mapping or {})
    for sig in mapping:
        if sig not in SIGNALS:
            raise DataError(f"--map {sig}=...: unknown signal {sig!r}; signals are "
                            f"{', '.join(SIGNALS)}")
    if not path.exists():
        raise DataError(f"{path}: no such file")
    if path.is_dir():
        raise DataError(f"{path}: is a folder; give a data file (CSV, MF4 or MAT) in it")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            ds = read_csv(path, mapping, progress=progress)
        elif suffix in (".mf4", ".mdf"):
            ds = read_mf4(path, mapping)
        elif suffix == ".mat":
            ds = read_mat(path, mapping)
        else:
            raise DataError(f"{path}: unknown file type {suffix!r}; use .csv, .mf4 or .mat")
    except OSError as exc:        # unreadable (permissions, a device, a vanished file)
        raise DataError(f"{path}: cannot read the file ({exc.strerror or exc}); check its "
                        "permissions") from None
    return ds.validate()


def parse_map(items: list[str] | None) -> dict[str, str]:
    """``["pressure=p_wheel_fl", ...]`` -> ``{"pressure": "p_wheel_fl"}``."""
    out: dict[str, str] = {}
    for item in items or []:
        if "=" not in item:
            raise DataError(f"--map {item!r}: expected NAME=CHANNEL, e.g. pressure=p_wheel")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def write_csv_dataset(path: Path, ds: Dataset) -> Path:
    from ehb.io import write_csv

    return write_csv(path, {"t": ds.t, "motor_pwm": ds.motor_pwm, "valve_pwm": ds.valve_pwm,
                            "pressure": ds.pressure})


def write_mf4_dataset(path: Path, ds: Dataset) -> Path:
    """Write the record as MDF 4.10 with channel names and units."""
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    sigs = [Signal(ds.motor_pwm, ds.t, name="motor_pwm", unit="-",
                   comment="motor PWM duty"),
            Signal(ds.valve_pwm, ds.t, name="valve_pwm", unit="-",
                   comment="reducing valve 6 PWM duty"),
            Signal(ds.pressure, ds.t, name="pressure", unit="MPa",
                   comment="wheel cylinder pressure (sensor)")]
    mdf.append(sigs, comment="ehb virtual test bench")
    from ehb.io import atomic_path

    try:
        with atomic_path(path) as tmp:       # keeps the .mf4 suffix asammdf wants
            mdf.save(str(tmp), overwrite=True)
    finally:
        mdf.close()
    return path
