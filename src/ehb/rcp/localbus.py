"""A python-can bus between processes of one machine, over Unix datagram sockets.

``can.Bus(interface="ehb_local", channel="bench")`` (registered as a
python-can interface plug-in by this package) joins the bus named ``channel``:
every endpoint listens on one Unix socket in a folder of its own for that
channel (under ``$XDG_RUNTIME_DIR`` or the temporary folder), and ``send``
delivers a frame to every other endpoint. Nothing leaves the machine
(no network interface is used), delivery is in order per sender, and a frame
sent before an endpoint joined is not seen by it, as on a real bus.

It stands in for a CAN adapter when the bench's unit and controller run as two
processes on one computer; on hardware use ``socketcan``, ``pcan``, ``vector``
or ``kvaser`` with the same code.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
import socket
import struct
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import can

#: arbitration id, flags (bit 0 extended, bit 1 remote, bit 2 error), dlc, timestamp
_HEADER = struct.Struct("<IBBd")
_REFRESH_S = 0.05


def channel_folder(channel: str) -> Path:
    """The folder whose sockets are the endpoints of bus ``channel``."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", channel):
        raise ValueError(f"ehb_local channel must be 1-64 letters, digits, '_', '.' or '-', "
                         f"got {channel!r}")
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    return Path(base) / f"ehb-can-{os.getuid()}" / channel


class LocalBus(can.BusABC):
    """One endpoint of a machine-local bus (module notes).

    Each endpoint listens on a ``SOCK_SEQPACKET`` Unix socket (message
    boundaries kept, and unlike datagram sockets no 10-frame receive queue)
    and connects to every other endpoint it finds in the channel's folder.
    """

    def __init__(self, channel: str = "ehb", **kwargs: Any) -> None:
        self.folder = channel_folder(str(channel))
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / f"{os.getpid()}-{uuid.uuid4().hex[:8]}.sock"
        self._listen = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._listen.bind(str(self.path))
        self._listen.listen(64)
        self._listen.setblocking(False)
        self._out: dict[str, socket.socket] = {}
        self._in: list[socket.socket] = []
        self._peers_at = -1.0
        self.channel_info = f"ehb_local channel {channel!r}"
        super().__init__(channel=channel, **kwargs)

    def _refresh(self) -> None:
        """Connect to endpoints that joined since the last look."""
        now = time.monotonic()
        if now - self._peers_at <= _REFRESH_S:
            return
        self._peers_at = now
        mine = self.path.name
        for p in self.folder.glob("*.sock"):
            key = str(p)
            if p.name == mine or key in self._out:
                continue
            s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            try:
                s.connect(key)
            except OSError:                      # a stale file: its owner has gone
                s.close()
                continue
            s.setblocking(False)
            self._out[key] = s

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._refresh()
        flags = (int(msg.is_extended_id) | int(msg.is_remote_frame) << 1
                 | int(msg.is_error_frame) << 2)
        payload = (_HEADER.pack(msg.arbitration_id, flags, msg.dlc, time.time())
                   + bytes(msg.data))
        for key, s in list(self._out.items()):
            try:
                s.send(payload)
            except BlockingIOError:
                pass            # that receiver stopped reading: the frame is lost, as on a bus
            except OSError:     # that endpoint has gone
                s.close()
                del self._out[key]

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                return
            conn.setblocking(False)
            self._in.append(conn)

    def _read(self) -> bytes | None:
        for s in list(self._in):
            try:
                raw = s.recv(_HEADER.size + 64)
            except BlockingIOError:
                continue
            except OSError:
                raw = b""
            if raw:
                return raw
            s.close()                            # the sender has gone
            self._in.remove(s)
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._accept()
        raw = self._read()
        if raw is None and (timeout is None or timeout > 0.0):
            deadline = None if timeout is None else time.monotonic() + timeout
            while raw is None:
                wait = None if deadline is None else max(deadline - time.monotonic(), 0.0)
                ready, _, _ = select.select([self._listen, *self._in], [], [], wait)
                if not ready:
                    return None, False
                self._accept()
                raw = self._read()
        if raw is None:
            return None, False
        arb, flags, dlc, stamp = _HEADER.unpack_from(raw)
        msg = can.Message(timestamp=stamp, arbitration_id=arb, is_extended_id=bool(flags & 1),
                          is_remote_frame=bool(flags & 2), is_error_frame=bool(flags & 4),
                          dlc=dlc, data=raw[_HEADER.size:], channel=self.channel_info)
        return msg, False

    def shutdown(self) -> None:
        super().shutdown()
        for s in [*self._out.values(), *self._in, self._listen]:
            s.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
