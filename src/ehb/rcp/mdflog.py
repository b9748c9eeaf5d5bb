"""ASAM MDF4 logging of a bench node, flushed every second.

Rows go into memory; a writer thread saves the whole record every
``flush_s`` to a temporary file and renames it over the log, so a crash or
Ctrl-C loses at most the last second and the log on disk is always a complete,
readable MDF4 file (asammdf's GUI, ``ehb identify``).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np


class MdfLog:
    """Channels with units, one time base; ``add`` a row per tick."""

    def __init__(self, path: str | Path, channels: dict[str, str], comment: str,
                 flush_s: float = 1.0) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mf4":
            raise ValueError(f"log file {self.path} must end in .mf4")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.channels = channels
        self.comment = comment
        self.flush_s = flush_s
        self._t: list[float] = []
        self._rows: list[tuple[float, ...]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="mdf-writer", daemon=True)
        self._thread.start()

    def add(self, t_s: float, *values: float) -> None:
        with self._lock:
            self._t.append(t_s)
            self._rows.append(values)

    def _loop(self) -> None:
        while not self._stop.wait(self.flush_s):
            self.flush()

    def flush(self) -> None:
        """Write everything logged so far (atomically replacing the file)."""
        from asammdf import MDF, Signal

        with self._lock:
            if not self._t:
                return
            t = np.array(self._t)
            data = np.array(self._rows, dtype=float)
        mdf = MDF(version="4.10")
        mdf.append([Signal(data[:, i], t, name=name, unit=unit)
                    for i, (name, unit) in enumerate(self.channels.items())],
                   comment=self.comment)
        tmp = self.path.with_name(f".tmp-{self.path.stem}.mf4")
        saved = Path(mdf.save(str(tmp), overwrite=True))
        mdf.close()
        saved.replace(self.path)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.flush()
