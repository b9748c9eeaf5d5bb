"""A run's output folder, replaced as a whole: never two runs mixed, never one half.

``run_folder(final)`` hands out a fresh hidden sibling folder to build the
run in; when the block ends, the sibling takes the place of ``final`` in one
step (Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two renames) and the
earlier run is deleted. An interrupted or failed build deletes its sibling and
leaves ``final`` as it was; a killed one leaves only a hidden sibling named
after its process, which the next run removes.

A folder ehb built holds the marker file ``.ehb-run`` (or, from before the
marker, a ``results.json`` with ``ehb_version``). A non-empty folder without
either (someone's own files) is replaced only with ``force``.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ehb.io import OutputError, output_dir, write_text

#: the file that says "ehb built this folder" (so it may be replaced without --force)
MARKER = ".ehb-run"


def _sibling_re(name: str) -> re.Pattern[str]:
    return re.compile(rf"^\.{re.escape(name)}\.(\d+)\.[^.]+\.(?:build|old)$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # someone else's live process
        return True
    return True


def remove_stale(final: Path) -> list[Path]:
    """Delete hidden build/old siblings of ``final`` whose process has ended."""
    pattern = _sibling_re(final.name)
    removed: list[Path] = []
    parent = final.parent if str(final.parent) else Path(".")
    if not parent.is_dir():
        return removed
    for p in parent.iterdir():
        m = pattern.match(p.name)
        if m and p.is_dir() and not _alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2); False where it is not available."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b),
                     rename_exchange) == 0


def is_ehb_run(folder: Path) -> bool:
    """Whether ehb built ``folder``: its marker, or an earlier run's ``results.json``."""
    if (folder / MARKER).exists():
        return True
    try:
        head = (folder / "results.json").read_text(encoding="utf-8")[:200]
    except (OSError, UnicodeDecodeError):
        return False
    return '"ehb_version"' in head


def check_replaceable(final: Path, force: bool, flag: str = "--out") -> None:
    """Refuse a file, or a non-empty folder that ehb did not build (without ``force``)."""
    if final.exists() and not final.is_dir():
        raise OutputError(f"{flag} {final}: is a file, not a folder; give a folder name")
    if final.is_dir() and not force and not is_ehb_run(final) and any(final.iterdir()):
        raise OutputError(f"{flag} {final}: the folder holds files that are not an ehb run; "
                          "pass --force to replace the folder as a whole, or give a new or "
                          "empty folder")


@contextmanager
def run_folder(final: str | Path, force: bool = False, flag: str = "--out") -> Iterator[Path]:
    """Build into a hidden sibling of ``final``; it replaces ``final`` when the block ends.

    Parameters
    ----------
    final : path
        The folder the run ends up in.
    force : bool
        Replace a non-empty ``final`` even when ehb did not build it.
    flag : str
        The option that named ``final``, for messages.

    Yields
    ------
    Path
        The folder to write the run into.
    """
    final = Path(final)
    check_replaceable(final, force, flag)
    parent = output_dir(final.parent if str(final.parent) else Path("."), flag)
    remove_stale(final)
    build = Path(tempfile.mkdtemp(dir=parent, prefix=f".{final.name}.{os.getpid()}.",
                                  suffix=".build"))
    try:
        yield build
        write_text(build / MARKER, "a run of ehb: `ehb reproduce --out` replaces this folder "
                                   "as a whole\n")
        os.chmod(build, 0o777 & ~_umask())   # mkdtemp makes it private
        _swap_in(build, final)
    finally:
        shutil.rmtree(build, ignore_errors=True)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _swap_in(build: Path, final: Path) -> None:
    if not final.exists():
        os.rename(build, final)
        return
    if _exchange(build, final):
        shutil.rmtree(build)                 # ``build`` now holds the earlier run
        return
    old = Path(tempfile.mkdtemp(dir=build.parent, prefix=f".{final.name}.{os.getpid()}.",
                                suffix=".old"))
    os.rename(final, old / "run")
    os.rename(build, final)
    shutil.rmtree(old, ignore_errors=True)
