"""Coverage-guided fuzzing (atheris) of the record readers: CSV, MF4 and MAT.

Each input's first byte picks the reader (``0``: CSV, ``1``: MF4, ``2``: MAT);
the rest is written to a file with that suffix and read by
``ehb.ident.data.read_dataset``. A reader may refuse a file only with
``DataError`` (the message ``ehb identify`` prints with exit status 2); any
other exception is a finding, and atheris saves the input that raised it.

The run starts from seeds made here (a small valid record in each format and
a few damaged copies), so the fuzzer begins inside the formats.

Run (CI does the first, a few seconds)::

    .venv/bin/python fuzz/fuzz_readers.py -runs=300 -seed=1
    .venv/bin/python fuzz/fuzz_readers.py -max_total_time=3600 fuzz/corpus
    .venv/bin/python fuzz/fuzz_readers.py crash-1234abcd     # replay a finding

libFuzzer's options apply (``-help=1``); a folder given last keeps the corpus
between runs, and ``-artifact_prefix=DIR/`` says where findings go. A finding
goes into ``tests/data`` with a test in ``tests/test_bad_input.py`` (as
``loadmat-crash-v5.mat``, which crashed scipy's MAT reader).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports(include=["ehb"]):
    from ehb.ident.data import DataError, read_dataset

SUFFIXES = (".csv", ".mf4", ".mat")
#: where inputs are written (libFuzzer ends the process without Python's clean-up, so
#: a caller that wants it gone names the folder: EHB_FUZZ_WORK=DIR)
WORK = Path(tempfile.mkdtemp(prefix="ehb-fuzz-", dir=os.environ.get("EHB_FUZZ_WORK")))


def _record() -> dict[str, object]:
    import numpy as np

    t = np.arange(40) * 0.001
    motor = np.where(t > 0.01, 0.8, 0.0)
    return {"t": t, "motor_pwm": motor, "valve_pwm": np.zeros(40),
            "pressure": np.cumsum(motor) * 0.01}


def seeds() -> list[bytes]:
    """A valid record in each format, and each cut short."""
    from asammdf import MDF, Signal
    from scipy.io import savemat

    rec = _record()
    lines = ["t,motor_pwm,valve_pwm,pressure"]
    lines += [",".join(f"{float(rec[k][i]):.6g}" for k in rec)  # type: ignore[index]
              for i in range(40)]
    csv = ("\n".join(lines) + "\n").encode()
    mdf = MDF(version="4.10")
    mdf.append([Signal(rec[k], rec["t"], name=k) for k in ("motor_pwm", "valve_pwm",
                                                           "pressure")])
    mf4_path = WORK / "seed.mf4"
    mdf.save(str(mf4_path), overwrite=True)
    mdf.close()
    mat = io.BytesIO()
    savemat(mat, rec)
    out = []
    for kind, data in enumerate((csv, mf4_path.read_bytes(), mat.getvalue())):
        out += [bytes([kind]) + data, bytes([kind]) + data[:len(data) // 2]]
    return out


def test_one_input(data: bytes) -> None:
    if not data:
        return
    path = WORK / f"input{SUFFIXES[data[0] % 3]}"
    path.write_bytes(data[1:])
    try:
        read_dataset(path)
    except DataError:
        pass


def main(argv: list[str]) -> None:
    corpus = [a for a in argv[1:] if not a.startswith("-")]
    if corpus and Path(corpus[0]).is_file():     # replay inputs (a finding), no seeds
        pass
    elif not corpus:                    # no corpus folder given: start from the seeds
        seed_dir = WORK / "seeds"
        seed_dir.mkdir()
        for i, s in enumerate(seeds()):
            (seed_dir / f"seed{i}").write_bytes(s)
        argv = [*argv, str(seed_dir)]
    else:
        Path(corpus[0]).mkdir(parents=True, exist_ok=True)
        for i, s in enumerate(seeds()):
            (Path(corpus[0]) / f"seed{i}").write_bytes(s)
    atheris.Setup(argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
