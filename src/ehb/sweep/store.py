"""A sweep's results on disk: Parquet part files, one row per run.

``DIR/parts/part-NNNNNN.parquet`` each hold a batch of finished runs. A part is
written to a temporary name in the same folder and renamed, so it appears
whole or not at all: a sweep killed at any point leaves only whole parts, and
the runs in them are the runs that are done. ``finished_ids`` reads them back
on a restart; ``read_columns`` reads only the columns a summary or a plot needs.

Columns: ``run_id`` (stable, derived from the spec), ``run_index`` (order in
the spec), ``sample``, ``maneuver``, ``controller``, ``seed``, ``duration_s``,
``settings`` (JSON of the motor GPC's settings, ``null`` for the defaults),
one column per swept parameter (its ``ehb params`` name), every metric of
``ehb simulate --json`` (``ehb.sim.batch.METRIC_KEYS``; ``null`` where it does
not apply or the run failed), ``status`` (``ok``, ``failed``: the run raised,
``invalid``: the parameter set failed its checks and was not run), ``error``,
``engine`` (``compiled`` or ``python``), ``plant_s`` (simulated seconds) and
``run_time_s`` (wall time of the run on its worker; the one column that
differs between two runs of the same spec).
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ehb.sim.batch import METRIC_KEYS
from ehb.sweep import PART_MAX_AGE_S, PART_RUNS

INT_METRICS = frozenset({"motor_starts", "valve_switches"})
#: columns that depend on the machine, not the spec
TIMING_COLUMNS = ("run_time_s",)
PART_RE = re.compile(r"^part-(\d{6})\.parquet$")


@contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed to ``path`` when the block ends.

    An error (or a kill) inside the block leaves ``path`` as it was.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)       # mkstemp makes it private; results are for reading
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def schema(param_names: Sequence[str]) -> pa.Schema:
    """The Parquet schema of a sweep over ``param_names``."""
    fields = [pa.field("run_id", pa.string(), nullable=False),
              pa.field("run_index", pa.int64(), nullable=False),
              pa.field("sample", pa.int64()), pa.field("maneuver", pa.string()),
              pa.field("controller", pa.string()), pa.field("seed", pa.int64()),
              pa.field("duration_s", pa.float64()), pa.field("settings", pa.string())]
    fields += [pa.field(name, pa.float64()) for name in param_names]
    fields += [pa.field(k, pa.int64() if k in INT_METRICS else pa.float64())
               for k in METRIC_KEYS]
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string()),
               pa.field("engine", pa.string()), pa.field("plant_s", pa.float64()),
               pa.field("run_time_s", pa.float64())]
    return pa.schema(fields)


def parts_dir(out: Path) -> Path:
    return out / "parts"


def part_files(out: Path) -> list[Path]:
    """The whole part files of ``out``, in the order they were written."""
    folder = parts_dir(out)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if PART_RE.match(p.name))


def finished_ids(out: Path) -> set[str]:
    """The ``run_id`` of every run recorded in ``out``'s parts."""
    done: set[str] = set()
    for p in part_files(out):
        done.update(pq.read_table(p, columns=["run_id"]).column(0).to_pylist())
    return done


def read_columns(out: Path, columns: Sequence[str]) -> pa.Table:
    """Only ``columns`` of every part of ``out``, as one table."""
    files = part_files(out)
    if not files:
        raise ValueError(f"{out} holds no results (no {parts_dir(out).name}/part-*.parquet)")
    return pa.concat_tables([pq.read_table(p, columns=list(columns)) for p in files])


class PartWriter:
    """Collects rows and writes them as whole part files.

    Parameters
    ----------
    out : Path
        The sweep's folder.
    schema : pyarrow.Schema
        From :func:`schema`.
    part_runs : int
        Rows per part; a part is also written every ``max_age_s`` seconds, so a
        killed sweep loses at most that much work.
    max_age_s : float
        Longest time a finished row waits in memory.
    """

    def __init__(self, out: Path, schema: pa.Schema, part_runs: int = PART_RUNS,
                 max_age_s: float = PART_MAX_AGE_S) -> None:
        if part_runs < 1:
            raise ValueError(f"part_runs must be >= 1, got {part_runs}")
        self.folder = parts_dir(out)
        self.folder.mkdir(parents=True, exist_ok=True)
        for stale in self.folder.glob(".part-*.tmp"):   # left by a killed sweep: not a part
            stale.unlink(missing_ok=True)
        self.schema = schema
        self.part_runs = part_runs
        self.max_age_s = max_age_s
        self.rows: list[dict[str, Any]] = []
        self.written = 0
        self._since = time.monotonic()
        existing = [int(m.group(1)) for p in part_files(out)
                    if (m := PART_RE.match(p.name)) is not None]
        self._next = max(existing, default=-1) + 1

    def add(self, rows: Sequence[dict[str, Any]]) -> None:
        """Queue finished rows; writes a part when enough have gathered."""
        if not self.rows:
            self._since = time.monotonic()
        self.rows.extend(rows)
        if (len(self.rows) >= self.part_runs
                or time.monotonic() - self._since >= self.max_age_s):
            self.flush()

    def flush(self) -> Path | None:
        """Write the queued rows as one part (atomically); the part's path, if any."""
        if not self.rows:
            return None
        table = pa.Table.from_pylist(self.rows, schema=self.schema)
        path = self.folder / f"part-{self._next:06d}.parquet"
        with atomic_file(path) as tmp:
            pq.write_table(table, tmp)
        self._next += 1
        self.written += len(self.rows)
        self.rows = []
        return path
