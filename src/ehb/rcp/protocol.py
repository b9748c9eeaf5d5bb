"""The bench's CAN messages: DBC through cantools, AUTOSAR-E2E-style protection.

``ehb_bench.dbc`` (shipped with the package) describes three messages:
``CtrlCmd`` (0x100, controller -> unit: motor and valve PWM, mode: by-wire, or
a request for the safe state or the hydraulic fallback), ``UnitStatus``
(0x200, unit -> controller, every unit tick: wheel pressure, pedal angle,
motor current, status) and ``UnitSupply`` (0x201, unit -> controller, once per
control period: the actuators' supply voltage, the unit's count of pressure
samples in a row that repeat the one before, and its count of ticks at which
valve 6's driver contradicted its command). All carry an alive counter
(4 bits, +1 per frame) and a
CRC-8 SAE J1850 over the data ID and payload bytes 1-7, as AUTOSAR's E2E
profile 1 does (polynomial 0x1D, initial value and final XOR 0xFF; the
AUTOSAR CRC library's check value for "123456789" is 0x4B).

``E2EChecker`` classifies each received frame: ``OK``, ``WRONG_CRC``,
``REPEATED`` (same counter again) or ``WRONG_SEQUENCE`` (a counter skipped).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import can
import cantools

CTRL_ID = 0x100
STATUS_ID = 0x200
SUPPLY_ID = 0x201

#: ``CtrlCmd.Mode``: by-wire, ask for the safe state, ask for the hydraulic fallback
MODE_NORMAL, MODE_SAFE, MODE_FALLBACK = 0, 1, 2
#: ``UnitStatus.WheelPressure``'s top raw value: the unit has no valid reading
NO_READING_MPA = 65.535
#: ``UnitStatus.MotorCurrent``'s top raw value: the unit reports no current
NO_CURRENT_A = 327.67
#: ``UnitSupply.SupplyVoltage``'s top raw value: the unit reports no supply voltage
NO_SUPPLY_V = 655.35
#: ``UnitSupply.PressureRepeats``: the top raw value says the unit cannot count (it does
#: not know the plant's sensor); the count saturates one below
NO_REPEATS = 255
#: ``UnitSupply.ValveDriveFaults``: the top raw value says the unit has no driver
#: feedback; the count saturates one below
NO_VALVE_CHECK = 255

OK, WRONG_CRC, REPEATED, WRONG_SEQUENCE = "ok", "wrong_crc", "repeated", "wrong_sequence"

STATUS_OK, STATUS_SAFE, STATUS_FALLBACK = 0, 1, 2


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


_TABLE = _crc_table()


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, final XOR 0xFF."""
    crc = 0xFF
    for b in data:
        crc = _TABLE[crc ^ b]
    return crc ^ 0xFF


def e2e_crc(data_id: int, payload: bytes) -> int:
    """The frame CRC over the data ID (low, high byte) and payload bytes 1-7."""
    return crc8_sae_j1850(bytes([data_id & 0xFF, (data_id >> 8) & 0xFF]) + payload[1:8])


@lru_cache(maxsize=1)
def database() -> Any:
    """The bench DBC, loaded once."""
    text = resources.files("ehb.rcp").joinpath("ehb_bench.dbc").read_text(encoding="utf-8")
    return cantools.database.load_string(text, database_format="dbc")


class E2EProtector:
    """Encodes a message with a running counter and the CRC."""

    def __init__(self, name: str) -> None:
        self.msg = database().get_message_by_name(name)
        self.counter = 0
        self._lo = {sg.name: float(sg.minimum) for sg in self.msg.signals}
        self._hi = {sg.name: float(sg.maximum) for sg in self.msg.signals}

    def frame(self, **signals: float) -> can.Message:
        """The next frame; each signal clipped to its DBC range first (a sensor
        past its range reads as the range's end)."""
        clipped = {name: min(max(float(v), self._lo[name]), self._hi[name])
                   for name, v in signals.items()}
        data = bytearray(self.msg.encode({"Crc": 0, "Counter": self.counter, **clipped},
                                         scaling=True, strict=False))
        data[0] = e2e_crc(self.msg.frame_id, bytes(data))
        self.counter = (self.counter + 1) & 0x0F
        return can.Message(arbitration_id=self.msg.frame_id, data=bytes(data),
                           is_extended_id=False)


@dataclass
class E2EChecker:
    """Checks CRC and counter of received frames of one message."""

    frame_id: int
    last_counter: int | None = None

    def check(self, data: bytes) -> str:
        if len(data) != 8 or data[0] != e2e_crc(self.frame_id, data):
            return WRONG_CRC
        counter = data[1] & 0x0F
        last, self.last_counter = self.last_counter, counter
        if last is None:
            return OK
        if counter == last:
            return REPEATED
        if counter != (last + 1) & 0x0F:
            return WRONG_SEQUENCE
        return OK


def decode(frame_id: int, data: bytes) -> dict[str, float]:
    """The physical signal values of a frame (cantools)."""
    return dict(database().decode_message(frame_id, data, scaling=True, decode_choices=False))
