"""ASAM MDF4 logging of a bench node, flushed every second.

Rows go into memory; a writer thread saves the whole record every
``flush_s`` to a temporary file and renames it over the log, so a crash or
Ctrl-C loses at most the last second and the log on disk is always a complete,
readable MDF4 file (asammdf's GUI, ``ehb identify``). A log that cannot be
written fails loudly: the folder is checked when the log opens, and a write
that fails later is kept and raised again by ``close`` (``LogError``), so the
run that owns the log does not end as if it had one.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from ehb.io import OutputError, atomic_path, output_dir


class LogError(OSError):
    """The log could not be written: the file, and the reason."""


class MdfLog:
    """Channels with units, one time base; ``add`` a row per tick."""

    def __init__(self, path: str | Path, channels: dict[str, str], comment: str,
                 flush_s: float = 1.0) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mf4":
            raise ValueError(f"log file {self.path} must end in .mf4")
        try:
            output_dir(self.path.parent, "--log")
        except OutputError as exc:
            raise LogError(str(exc)) from None
        self.error: str | None = None
        self.channels = channels
        self.comment = comment
        self.flush_s = flush_s
        self._t: list[float] = []
        self._rows: list[tuple[float, ...]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="mdf-writer", daemon=True)
        self._thread.start()

    def add(self, t_s: float, *values: float) -> None:
        # no lock: list.append is atomic, and the writer copies only whole rows; a
        # lock here could be left held by a Ctrl-C between its acquire and the
        # with-block, and the final flush would then wait for it forever
        self._t.append(t_s)
        self._rows.append(values)

    def _loop(self) -> None:
        while not self._stop.wait(self.flush_s):
            try:
                self.flush()
            except Exception as exc:  # kept for close(): the bench thread must not die
                self.error = f"cannot write the log {self.path}: {exc}"
                return

    def flush(self) -> None:
        """Write everything logged so far (atomically replacing the file)."""
        from asammdf import MDF, Signal

        n = min(len(self._t), len(self._rows))     # the rows complete at this instant
        if n == 0:
            return
        t = np.array(self._t[:n])
        data = np.array(self._rows[:n], dtype=float)
        mdf = MDF(version="4.10")
        mdf.append([Signal(data[:, i], t, name=name, unit=unit)
                    for i, (name, unit) in enumerate(self.channels.items())],
                   comment=self.comment)
        try:
            with atomic_path(self.path) as tmp:      # keeps the .mf4 suffix asammdf wants
                mdf.save(str(tmp), overwrite=True)
        finally:
            mdf.close()

    def close(self) -> None:
        """Stop the writer and write the whole record; ``LogError`` if it could not."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        try:
            self.flush()
        except Exception as exc:
            self.error = self.error or f"cannot write the log {self.path}: {exc}"
        if self.error is not None:
            raise LogError(self.error)
