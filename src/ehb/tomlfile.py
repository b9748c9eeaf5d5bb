"""ehb's own TOML files (model files, controller files): writing values exactly, reading
them typed, every error naming the file and the field.

Floats are written with ``repr`` so they read back to the same bits; a reader
(:class:`Reader`) raises the file kind's error (a :class:`FileFormatError`)
with the file, the dotted field name and, for a missing field, the command
that writes the file again.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np


class FileFormatError(ValueError):
    """An ehb file that cannot be used; the message names the file and the field."""


def toml_float(x: float) -> str:
    """A float as TOML that reads back to the same bits (``repr``)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite value {x!r} to a model file")
    return repr(x)


def toml_floats(xs: np.ndarray | list[float]) -> str:
    """A list of floats as TOML, each read back to the same bits."""
    return "[" + ", ".join(toml_float(x) for x in np.asarray(xs, dtype=float).tolist()) + "]"


def toml_str(text: str) -> str:
    """A TOML basic string."""
    esc = text.replace("\\", "\\\\").replace('"', '\\"')
    esc = "".join(c if c >= " " else f"\\u{ord(c):04x}" for c in esc)
    return f'"{esc}"'


class Reader:
    """Typed access to one table, every error naming the file and field.

    ``error`` is the file kind's error, ``rewrite`` the command that writes the
    file (named for a missing field).
    """

    def __init__(self, path: Path, table: dict[str, Any], where: str,
                 error: type[FileFormatError], rewrite: str) -> None:
        self.path, self.table, self.where = path, table, where
        self.error, self.rewrite = error, rewrite       # the file kind's error, its writer

    def fail(self, key: str, why: str) -> FileFormatError:
        name = f"{self.where}.{key}" if self.where else key
        return self.error(f"{self.path}: {name} {why}")

    def get(self, key: str) -> Any:
        if key not in self.table:
            raise self.fail(key, f"is missing (a truncated file? write it again with "
                                 f"{self.rewrite})")
        return self.table[key]

    def string(self, key: str) -> str:
        v = self.get(key)
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {v!r}")
        return v

    def integer(self, key: str, lo: int = 0) -> int:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise self.fail(key, f"must be a whole number >= {lo}, got {v!r}")
        return v

    def number(self, key: str) -> float:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(key, f"must be a finite number, got {v!r}")
        return float(v)

    def floats(self, key: str, min_len: int = 1) -> np.ndarray:
        v = self.get(key)
        if (not isinstance(v, list) or len(v) < min_len
                or any(isinstance(x, bool) or not isinstance(x, (int, float))
                       or not math.isfinite(x) for x in v)):
            raise self.fail(key, f"must be a list of at least {min_len} finite numbers, "
                                 f"got {v!r}")
        return np.array([float(x) for x in v])

    def ints(self, key: str) -> tuple[int, ...]:
        v = self.get(key)
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int)
                                          or x < 0 for x in v):
            raise self.fail(key, f"must be a list of whole numbers >= 0, got {v!r}")
        return tuple(v)

    def sub(self, key: str) -> Reader:
        v = self.get(key)
        if not isinstance(v, dict):
            raise self.fail(key, "must be a table")
        name = f"{self.where}.{key}" if self.where else key
        return Reader(self.path, v, name, self.error, self.rewrite)

    def unknown(self, known: set[str]) -> None:
        extra = sorted(set(self.table) - known)
        if extra:
            raise self.fail(extra[0], f"is not a model-file field; known here: "
                                      f"{', '.join(sorted(known))}")


_T = TypeVar("_T")


def read_file_text(path: Path, what: str, error: type[FileFormatError], writer: str) -> str:
    """The text of a file ehb wrote (``what`` in words, ``writer`` the command that writes
    it); ``error`` naming the file for a missing or unreadable one."""
    return _read(path, what, error, writer, lambda: path.read_text(encoding="utf-8"))


def read_file_bytes(path: Path, what: str, error: type[FileFormatError], writer: str
                    ) -> tuple[bytes, str]:
    """:func:`read_file_text` from one read of the bytes: the bytes (to hash) and their
    text (UTF-8; line ends as in the file)."""
    raw = _read(path, what, error, writer, path.read_bytes)
    return raw, _read(path, what, error, writer, lambda: raw.decode("utf-8"))


def _read(path: Path, what: str, error: type[FileFormatError], writer: str,
          read: Callable[[], _T]) -> _T:
    try:
        return read()
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist; write one with {writer}") from None
    except IsADirectoryError:
        raise error(f"{what} {path} is a folder; give the FILE.toml that {writer} "
                    "wrote") from None
    except UnicodeDecodeError:
        raise error(f"{what} {path} is not text (UTF-8): not a file ehb wrote; give the "
                    f"FILE.toml that {writer} wrote") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be read ({exc.strerror or exc}); check its "
                    "permissions") from None


def loads_toml(text: str, path: Path, error: type[FileFormatError], writer: str
               ) -> dict[str, Any]:
    """``tomllib.loads``; ``error`` naming the file (a truncated one, most likely) if it fails."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc}); a truncated file? write it again with "
                    f"{writer}") from None


