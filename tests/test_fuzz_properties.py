"""Property tests (hypothesis) of the input paths: any input is refused cleanly or read right.

* CSV reader: any bytes give columns or a ``DataError``, never another exception;
  numbers written by ``ehb.io.write_csv`` come back to its 9 significant digits;
* TOML parameters: any text and any value give a ``PlantParams`` or a
  ``ValueError`` (the CLI turns it into exit 2);
* CLI numbers: any string given to a numeric flag parses into its range or
  exits 2 (parsing only, nothing runs);
* bus: ``E2EChecker.check`` classifies any payload without raising, a frame
  that fails its CRC is never ``OK``; ``decode`` of a frame that passes never
  raises; the unit's safety state machine and the unit node never actuate from
  a frame that failed its checks.

Seeds: hypothesis's own database/derandomisation as configured; example counts
are kept small so that the file runs in seconds.
"""

from __future__ import annotations

import math
import string
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehb.cli import build_parser
from ehb.ident.csvread import read_csv_columns
from ehb.ident.data import DataError
from ehb.io import write_csv
from ehb.params import PlantParams
from ehb.rcp.protocol import (
    CTRL_ID,
    OK,
    REPEATED,
    WRONG_CRC,
    WRONG_SEQUENCE,
    E2EChecker,
    E2EProtector,
    decode,
    e2e_crc,
)
from ehb.rcp.safety import UnitSafety

FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
VERDICTS = (OK, WRONG_CRC, REPEATED, WRONG_SEQUENCE)

# --- CSV -----------------------------------------------------------------------------------

CSV_CHARS = st.sampled_from(list("0123456789.,-+eE \t\n;\"abtnpi") + ["\r\n", "\ufeff",
                                                                     "\x00", "\xe9"])


@FAST
@given(st.one_of(st.binary(max_size=300),
                 st.lists(CSV_CHARS, max_size=200).map("".join).map(str.encode),
                 st.lists(CSV_CHARS, max_size=200).map(
                     lambda cs: ("t,motor_pwm,valve_pwm,pressure\n" + "".join(cs)).encode())))
def test_any_csv_bytes_give_columns_or_a_data_error(tmp_path: Path, data: bytes) -> None:
    p = tmp_path / "f.csv"
    p.write_bytes(data)
    try:
        cols = read_csv_columns(p, chunk_rows=7)
    except DataError as exc:
        assert str(p) in str(exc) and "\n" not in str(exc)
        return
    sizes = {c.size for c in cols.values()}
    assert len(sizes) == 1 and sizes != {0}
    assert all(c.dtype == np.float64 for c in cols.values())


@FAST
@given(st.lists(st.tuples(*[st.floats(allow_nan=False, allow_infinity=False, width=64)] * 3),
                min_size=1, max_size=40),
       st.integers(1, 50))
def test_written_csv_numbers_come_back(tmp_path: Path, rows: list[tuple[float, ...]],
                                       chunk: int) -> None:
    arr = np.array(rows)
    p = write_csv(tmp_path / "r.csv", {"a": arr[:, 0], "b": arr[:, 1], "c": arr[:, 2]})
    cols = read_csv_columns(p, chunk_rows=chunk)
    for i, name in enumerate("abc"):
        # write_csv keeps 9 significant digits (``%.9g``)
        np.testing.assert_allclose(cols[name], arr[:, i], rtol=1e-8, atol=0)


# --- TOML ----------------------------------------------------------------------------------

TOML_VALUES = st.one_of(st.floats(), st.integers(-10**30, 10**30), st.booleans(),
                        st.text(string.ascii_letters + string.digits + " .-+", max_size=5),
                        st.lists(st.floats(allow_nan=False), max_size=2))
FIELDS = [(sec, name) for sec, name in (row[0].split(".") for row in PlantParams().table())]


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


@FAST
@given(st.sampled_from(FIELDS), TOML_VALUES)
def test_any_parameter_value_is_taken_or_refused_by_name(tmp_path: Path,
                                                         field: tuple[str, str],
                                                         value: object) -> None:
    sec, name = field
    p = tmp_path / "p.toml"
    p.write_text(f"[{sec}]\n{name} = {_toml_value(value)}\n")
    try:
        params = PlantParams.from_toml(p)
    except ValueError as exc:
        assert f"{sec}.{name}" in str(exc) or name in str(exc), str(exc)
        return
    got = getattr(getattr(params, sec), name)
    assert isinstance(got, (int, float)) and math.isfinite(got)


@FAST
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_any_toml_bytes_give_params_or_a_value_error(tmp_path: Path, data: bytes) -> None:
    p = tmp_path / "p.toml"
    p.write_bytes(data)
    try:
        PlantParams.from_toml(p)
    except ValueError as exc:
        assert str(p) in str(exc)


# --- CLI numbers ---------------------------------------------------------------------------

NUMBER_TEXT = st.one_of(st.text(max_size=12), st.floats().map(repr), st.integers().map(str),
                        st.sampled_from(["nan", "inf", "-inf", "1e309", "0x10", "1_0", " 5",
                                         "-0", "3.", ".5", "1e-320"]))
FLAGS = [("simulate", "--duration", lambda v: math.isfinite(v) and v > 0),
         ("simulate", "--target", lambda v: math.isfinite(v) and v > 0),
         ("simulate", "--gamma", lambda v: math.isfinite(v) and v >= 0),
         ("simulate", "--seed", lambda v: isinstance(v, int) and v >= 0),
         ("simulate", "--np", lambda v: isinstance(v, int) and v >= 1),
         ("identify", "--delay", lambda v: v is None or 0 <= v <= 100),
         ("identify", "--na", lambda v: isinstance(v, int) and 1 <= v <= 10),
         ("rcp", "--duration", lambda v: math.isfinite(v) and v > 0)]


@FAST
@given(st.sampled_from(FLAGS), NUMBER_TEXT)
def test_numeric_flags_parse_into_range_or_exit_2(capsys, flag, text: str) -> None:
    command, option, ok = flag
    argv = [command, *(["run"] if command == "rcp" else []), f"{option}={text}"]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        assert option in capsys.readouterr().err
        return
    value = getattr(args, option.lstrip("-").replace("-", "_"))
    assert ok(value), (text, value)


# --- the bus: E2E check, decode, the unit's safety ------------------------------------------

@FAST
@given(st.binary(max_size=12), st.integers(0, 0x7FF))
def test_any_payload_is_classified_never_raises(data: bytes, frame_id: int) -> None:
    checker = E2EChecker(frame_id)
    verdict = checker.check(data)
    assert verdict in VERDICTS
    if len(data) != 8 or data[0] != e2e_crc(frame_id, data):
        assert verdict == WRONG_CRC
        assert checker.last_counter is None          # a bad frame moves no counter


@FAST
@given(st.binary(min_size=7, max_size=7))
def test_a_frame_that_passes_decodes_without_raising(body: bytes) -> None:
    data = bytes([0]) + body
    data = bytes([e2e_crc(CTRL_ID, data)]) + body
    assert E2EChecker(CTRL_ID).check(data) == OK
    sig = decode(CTRL_ID, data)
    assert {"MotorPwm", "ValvePwm", "Mode"} <= set(sig)
    assert all(math.isfinite(float(v)) for v in sig.values())


TICK_FRAMES = st.lists(st.lists(st.tuples(st.sampled_from(VERDICTS), st.booleans()),
                                max_size=3), min_size=1, max_size=60)


@FAST
@given(TICK_FRAMES, st.integers(1, 5), st.integers(1, 20))
def test_safety_never_actuates_on_a_tick_with_a_bad_frame(ticks, timeout: int,
                                                          fallback: int) -> None:
    s = UnitSafety(timeout_ticks=timeout, fallback_ticks=fallback)
    last_valid: int | None = None
    for k, frames in enumerate(ticks):
        bad = False
        for verdict, safe_request in frames:
            applies = s.frame(k, verdict, safe_request)
            assert applies == (verdict == OK)          # a failed frame is never applied
            bad |= verdict != OK
            if verdict == OK:
                last_valid = k
        s.tick(k)
        if s.actuate:
            assert not bad and last_valid is not None
            assert k - last_valid <= timeout
            assert not s.fallback
        if last_valid is None:
            assert not s.actuate                       # unarmed until a valid command
        if s.fallback:
            assert not s.actuate


@pytest.fixture(scope="module")
def unit_bus():
    import can

    from ehb.rcp.nodes import UnitNode

    channel = "ehb-fuzz-unit"
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
             for _ in range(2)]
    unit = UnitNode(buses[0], PlantParams())
    yield unit, buses[1]
    for b in buses:
        b.shutdown()


FRAMES = st.lists(st.one_of(
    st.tuples(st.just("valid"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(st.just("corrupt"), st.binary(min_size=0, max_size=8), st.integers(0, 7))),
    min_size=1, max_size=40)


@FAST
@given(FRAMES)
def test_unit_never_actuates_from_a_frame_that_fails_its_checks(unit_bus, frames) -> None:
    import can

    unit, tx = unit_bus
    unit.reset()
    proto = E2EProtector("CtrlCmd")
    mirror = E2EChecker(CTRL_ID)                      # the unit's check, frame by frame
    applied: tuple[float, float] | None = None      # the last command that passed
    for k, (kind, a, b) in enumerate(frames):
        if kind == "valid":
            data = bytes(proto.frame(MotorPwm=a, ValvePwm=b, Mode=0).data)
        else:
            # a random payload, or one of a valid frame's bits flipped
            raw = bytearray(a) if len(a) == 8 else None
            data = bytes(a) if raw is None else bytes(proto.frame(MotorPwm=0.5,
                                                                  ValvePwm=0.0, Mode=0).data)
            if raw is not None:
                flipped = bytearray(data)
                flipped[b] ^= 1 << (b % 8)
                data = bytes(flipped)
        bad = mirror.check(data) != OK
        if not bad:
            sig = decode(CTRL_ID, data)
            applied = (min(max(float(sig["MotorPwm"]), 0.0), 1.0),
                       min(max(float(sig["ValvePwm"]), 0.0), 1.0))
        tx.send(can.Message(arbitration_id=CTRL_ID, data=data, is_extended_id=False))
        unit.tick(k)
        am, av = unit.report.rows[-1][2:4]
        if bad:
            assert (am, av) == (0.0, 0.0)
        elif (am, av) != (0.0, 0.0):
            assert applied is not None and (am, av) == pytest.approx(applied)
