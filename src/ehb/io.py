"""Writing run outputs: time series as CSV, metrics as JSON, written atomically.

Each file is written to a unique temporary name beside its target and renamed
into place (``atomic_path``), so an interrupted or killed run never leaves a
half-written file under a final name. Every writer of the package (PNG, CSV,
JSON, HTML, TOML, MF4) goes through ``atomic_path``; ``output_dir`` checks an
output folder before a run starts, so a bad ``--out`` fails first, not last.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

#: every temporary name holds this, so that checks can tell them from outputs
TMP_MARK = ".tmp"


class OutputError(ValueError):
    """An output that cannot be written where asked, with the reason and the fix."""


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A unique temporary path beside ``path``; renamed to ``path`` when the block ends.

    The temporary name keeps the suffix (``.fig8.k3j2.tmp.png``) for writers that
    pick the format from it (matplotlib, asammdf). If the block raises, the
    temporary file is removed and ``path`` is untouched.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "a.txt") as tmp:
    ...     _ = tmp.write_text("done")
    >>> sorted(p.name for p in d.iterdir())
    ['a.txt']
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.",
                                suffix=f"{TMP_MARK}{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())     # mkstemp makes it private; files are for reading
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return path


def _atomic_write(path: Path, text: str) -> Path:
    return write_text(path, text)


def output_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) and check it can be written.

    Raises ``OutputError`` naming the flag, the problem and the fix: a file in
    the way, a file among the parents, a folder without write permission.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path}: is a file, not a folder; give a folder name")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{flag} {path}: {parent} is a file, so no folder can be "
                              "made under it; give another folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".ehb-probe.", suffix=TMP_MARK)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{flag} {path}: cannot write there ({exc.strerror or exc}); "
                          "give a folder you may write to") from None
    return path


def check_writable_file(path: str | Path, flag: str) -> Path:
    """Check that the file ``path`` could be created (its folder made and written)."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a folder; give a file name")
    if not path.parent.exists() and not any(p.exists() and not p.is_dir()
                                            for p in path.parents):
        raise OutputError(f"{flag} {path}: the folder {path.parent} does not exist; "
                          "create it first")
    output_dir(path.parent, flag)
    return path


def jsonable(value: Any) -> Any:
    """Plain JSON types: NaN and infinities become ``None``, numpy scalars floats."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON."""
    return _atomic_write(Path(path), json.dumps(jsonable(data), indent=2) + "\n")


def write_csv(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length columns with a header line of their names."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(f"{v:.9g}" for v in row) for row in data]
    return _atomic_write(Path(path), "\n".join(lines) + "\n")
