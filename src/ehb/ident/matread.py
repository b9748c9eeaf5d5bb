"""MATLAB ``.mat`` records: v5 through scipy, v7.3 (HDF5) through h5py.

Plain numeric variables, or a ControlDesk-style recording struct with
``X(1).Data`` the time and ``Y(k).Name`` / ``Y(k).Data`` the signals.
:func:`read_mat_columns` gives every numeric signal by name;
``ehb.ident.data.read_mat`` picks the record's four signals from them. A
damaged file is a ``DataError`` naming it and the fix, never a crash of
``ehb`` (scipy's v5 reader runs in a forked child).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ehb.ident.data import DataError


def _numbers(value: Any, what: str, src: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DataError(f"{src}: {what} holds {type(value).__name__}, not numbers; map a "
                        "numeric signal with --map NAME=CHANNEL") from None


def _mat_struct_signals(rec: Any, src: str = "<memory>") -> dict[str, np.ndarray]:
    """Signals of a ControlDesk-style recording struct: X(1).Data, Y(k).Name/Data."""
    cols: dict[str, np.ndarray] = {}
    X, Y = rec["X"], rec["Y"]
    need = "a ControlDesk recording needs X(1).Data (the time) and Y(k).Name / Y(k).Data"
    if not X or not isinstance(X[0], dict) or "Data" not in X[0]:
        raise DataError(f"{src}: the recording struct has no X(1).Data; {need}")
    cols["t"] = _numbers(X[0]["Data"], "X(1).Data", src)
    for k, y in enumerate(Y, start=1):
        if not isinstance(y, dict) or "Name" not in y or "Data" not in y:
            have = ", ".join(sorted(y)) if isinstance(y, dict) else type(y).__name__
            raise DataError(f"{src}: Y({k}) of the recording struct has no Name or no Data "
                            f"(it has {have or 'no fields'}); {need}")
        cols[str(y["Name"])] = _numbers(y["Data"], f"Y({k}).Data ({y['Name']})", src)
    return cols


def read_mat_columns(path: Path) -> dict[str, np.ndarray]:
    """Every numeric signal of a MAT file (v5 or v7.3), by name (module notes)."""
    src = str(path)
    with path.open("rb") as fh:
        head = fh.read(128)
    if b"MATLAB 7.3" in head or head[:8] == b"\x89HDF\r\n\x1a\n":
        try:
            cols73 = _read_mat73(path, src)
        except DataError:
            raise
        except Exception as exc:  # h5py reports damage as OSError, KeyError, ValueError
            raise DataError(f"{src}: not a readable MAT v7.3 (HDF5) file ({exc}); it may be "
                            "truncated or damaged: save or copy it again") from None
        return cols73
    raw = _loadmat_isolated(path, src)
    vars_ = {k: v for k, v in raw.items() if not k.startswith("__")}
    cols: dict[str, np.ndarray] = {}
    for k, v in vars_.items():
        if isinstance(v, dict) and "X" in v and "Y" in v:
            cols.update(_mat_struct_signals(_as_struct(v), src))
        elif isinstance(v, np.ndarray) and v.dtype.kind in "fiu":
            cols[k] = np.asarray(v, dtype=float).ravel()
    return cols


def _loadmat_child(path: str, conn: Any) -> None:
    import faulthandler

    from scipy.io import loadmat

    faulthandler.disable()       # a crash here is reported by the parent, in one line
    try:
        conn.send(loadmat(path, simplify_cells=True))
    except Exception as exc:
        conn.send(f"{exc}")
    finally:
        conn.close()


def _loadmat_isolated(path: Path, src: str) -> dict[str, Any]:
    """scipy's ``loadmat`` in a forked child process, where fork exists.

    A damaged v5 file can crash scipy's compiled reader (a segmentation fault
    that ``fuzz/fuzz_readers.py`` found with scipy 1.17.1); in a child the crash
    becomes a ``DataError`` instead of ending ``ehb``.
    """
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        from scipy.io import loadmat

        try:
            return dict(loadmat(str(path), simplify_cells=True))
        except Exception as exc:
            raise DataError(f"{src}: not a readable MAT file ({exc})") from None
    ctx = mp.get_context("fork")
    here, there = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_loadmat_child, args=(str(path), there), name="ehb-loadmat")
    proc.start()
    there.close()
    try:
        got = here.recv()
    except EOFError:
        got = None
    finally:
        here.close()
        proc.join()
    if got is None:
        raise DataError(f"{src}: the MAT reader (scipy) crashed on this file (exit "
                        f"{proc.exitcode}); the file is damaged: save or copy it again")
    if isinstance(got, str):
        raise DataError(f"{src}: not a readable MAT file ({got})")
    return dict(got)


def _as_struct(v: dict[str, Any]) -> dict[str, Any]:
    X = v["X"] if isinstance(v["X"], (list, np.ndarray)) else [v["X"]]
    Y = v["Y"] if isinstance(v["Y"], (list, np.ndarray)) else [v["Y"]]
    return {"X": list(X), "Y": list(Y)}


def _read_mat73(path: Path, src: str) -> dict[str, np.ndarray]:
    import h5py

    cols: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        def text(ds: Any) -> str:
            return "".join(chr(int(c)) for c in np.asarray(ds).ravel())

        for key, item in f.items():
            if key.startswith("#"):
                continue
            if isinstance(item, h5py.Dataset) and item.dtype.kind in "fiu":
                cols[key] = np.asarray(item, dtype=float).ravel()
            elif isinstance(item, h5py.Group) and "X" in item and "Y" in item:
                # struct arrays in v7.3 store fields as arrays of object references
                for part, fields in (("X", ("Data",)), ("Y", ("Name", "Data"))):
                    missing = [f_ for f_ in fields if f_ not in item[part]]
                    if missing:
                        raise DataError(f"{src}: {key}.{part} of the recording struct has no "
                                        f"{' or '.join(missing)}; a ControlDesk recording "
                                        "needs X(1).Data (the time) and Y(k).Name / Y(k).Data")
                xd = item["X"]["Data"]
                cols["t"] = np.asarray(f[xd[0, 0]] if xd.dtype.kind == "O" else xd,
                                       dtype=float).ravel()
                yn, ydat = item["Y"]["Name"], item["Y"]["Data"]
                for k in range(yn.shape[0]):
                    name = text(f[yn[k, 0]])
                    cols[name] = np.asarray(f[ydat[k, 0]], dtype=float).ravel()
    return cols
