"""Reading a bench CSV in chunks: bounded memory, a progress bar, exact error lines.

A CSV of ten million rows is read ``CHUNK_ROWS`` lines at a time; each chunk is
parsed by numpy's C reader (``numpy.loadtxt``) into a block of floats, and the
blocks are joined once at the end. Memory then stays near the size of the final
arrays (8 bytes per cell) instead of Python's dozens of bytes per parsed cell.
When numpy refuses a chunk, the chunk is parsed again field by field to name
the line and column of the first bad cell.

What is refused, with the reason and the fix (``DataError``): a file that is
not UTF-8 text or is binary, a byte-order mark, semicolon separators, rows
with a wrong number of fields, cells that are not numbers, a header without
data. Pressure, PWM and time are checked later by ``Dataset.validate``.
"""

from __future__ import annotations

import itertools
import sys
import warnings
from pathlib import Path

import numpy as np

#: lines parsed at a time (about 10 MB of text for four columns)
CHUNK_ROWS = 200_000
#: files above this size show a progress bar (on a terminal)
PROGRESS_MIN_BYTES = 20_000_000
BOM = b"\xef\xbb\xbf"


def _error(msg: str) -> Exception:
    from ehb.ident.data import DataError

    return DataError(msg)


def _check_head(path: Path, src: str) -> None:
    """Refuse binary files, byte-order marks and other encodings before parsing."""
    with path.open("rb") as fh:
        head = fh.read(65536)
    if head.startswith(BOM):
        raise _error(f"{src}: the file begins with a UTF-8 byte-order mark (BOM), as "
                     "spreadsheet programs write for 'CSV UTF-8'; save it as plain CSV "
                     "(or remove the first 3 bytes)")
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise _error(f"{src}: the file is UTF-16 text; save it as UTF-8 CSV")
    if b"\x00" in head:
        raise _error(f"{src}: the file is binary (it holds NUL bytes), not a CSV text; give "
                     "a CSV, or an .mf4/.mat record with its own suffix")


def _decode_error(src: str, exc: UnicodeDecodeError, line: int | None) -> Exception:
    where = f"line {line}" if line is not None else f"byte {exc.start}"
    return _error(f"{src}: not UTF-8 text ({where}: byte 0x{exc.object[exc.start]:02x}); "
                  "is it binary, or in another encoding? save it as UTF-8 CSV")


def _header(line: str, src: str) -> list[str]:
    if ";" in line and "," not in line:
        raise _error(f"{src}: the header is separated by semicolons (a spreadsheet export "
                     "with decimal commas?); ehb reads comma-separated values with a dot "
                     "as decimal point: export again with ',' as separator")
    names = [h.strip().strip('"') for h in line.rstrip("\r\n").split(",")]
    if not any(names):
        raise _error(f"{src}: the first line is empty; it must be the header "
                     "t,motor_pwm,valve_pwm,pressure")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise _error(f"{src}: the header names the column(s) {', '.join(dup)} twice; give "
                     "each column its own name")
    return names


def _locate(lines: list[str], first_line: int, header: list[str], src: str) -> Exception:
    """The first bad field of a chunk numpy refused: line, column, value."""
    for ln, text in enumerate(lines, start=first_line):
        if not text.strip():
            continue
        cells = text.rstrip("\r\n").split(",")
        if len(cells) != len(header):
            extra = ("; it is separated by semicolons: export with ','" if ";" in text and
                     len(cells) == 1 else "")
            return _error(f"{src}: line {ln} has {len(cells)} fields, the header "
                          f"{len(header)}{extra}")
        for name, cell in zip(header, cells, strict=True):
            try:
                float(cell.strip().strip('"'))
            except ValueError:
                hint = " (a decimal comma? use a dot)" if "," in cell or cell.count(".") > 1 \
                    else ""
                return _error(f"{src}: line {ln}, column {name}: {cell!r} is not a "
                              f"number{hint}")
    return _error(f"{src}: lines {first_line}-{first_line + len(lines) - 1} could not be "
                  "read as numbers")


def _parse(lines: list[str], first_line: int, header: list[str], src: str) -> np.ndarray:
    try:
        with warnings.catch_warnings():      # a chunk of blank lines is no data, not news
            warnings.simplefilter("ignore", UserWarning)
            block = np.loadtxt(lines, delimiter=",", dtype=float, ndmin=2, quotechar='"',
                               comments=None)
    except ValueError:
        raise _locate(lines, first_line, header, src) from None
    if block.size and block.shape[1] != len(header):
        raise _locate(lines, first_line, header, src)
    return block


def read_csv_columns(path: Path, chunk_rows: int = CHUNK_ROWS,
                     progress: bool = False) -> dict[str, np.ndarray]:
    """Columns of a numeric CSV with a header line, read ``chunk_rows`` lines at a time.

    Parameters
    ----------
    path : Path
        The CSV file (UTF-8, ``,`` separated, ``.`` decimal point).
    chunk_rows : int
        Lines parsed per chunk; memory beyond the result is about this many lines.
    progress : bool
        Show a tqdm progress bar (bytes read) on stderr for files above
        ``PROGRESS_MIN_BYTES`` when stderr is a terminal.

    Returns
    -------
    dict of str to ndarray
        Header name -> 1-D float column.
    """
    src = str(path)
    _check_head(path, src)
    size = path.stat().st_size
    from tqdm import tqdm

    bar = tqdm(total=size, unit="B", unit_scale=True, desc=f"reading {path.name}",
               file=sys.stderr, disable=None if progress and size > PROGRESS_MIN_BYTES
               else True, leave=False)
    blocks: list[np.ndarray] = []
    line_no = 1
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            try:
                first = fh.readline()
            except UnicodeDecodeError as exc:
                raise _decode_error(src, exc, 1) from None
            header = _header(first, src)
            bar.update(len(first))
            line_no = 2
            while True:
                try:
                    lines = list(itertools.islice(fh, chunk_rows))
                except UnicodeDecodeError as exc:
                    raise _decode_error(src, exc, None) from None
                if not lines:
                    break
                blocks.append(_parse(lines, line_no, header, src))
                line_no += len(lines)
                bar.update(sum(len(s) for s in lines))
                del lines
    finally:
        bar.close()
    blocks = [b for b in blocks if b.size]
    if not blocks:
        raise _error(f"{src}: the file has a header but no data rows")
    data = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
    del blocks
    # contiguous columns, made one at a time (a column of ``data`` is a strided view)
    return {name: np.ascontiguousarray(data[:, i]) for i, name in enumerate(header)}
