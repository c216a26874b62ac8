"""Just enough MAVLink framing to route raw datagrams: split frames, read COMMAND_ACK.

The autopilot peer owns its UDP socket and hands bytes to MAVSDK through a raw://
connection, so it can see (and drop) what MAVSDK's own server plugins would send.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from typing import NamedTuple

STX_V1 = 0xFE
STX_V2 = 0xFD
MSG_HEARTBEAT = 0
MSG_COMMAND_ACK = 77
_SIGNED = 0x01


class Frame(NamedTuple):
    msg_id: int
    sys_id: int
    comp_id: int
    payload: bytes
    raw: bytes


def split_frames(buf: bytes) -> Iterator[Frame]:
    """Yield every complete MAVLink v1/v2 frame in `buf`; bytes between frames are skipped."""
    i, n = 0, len(buf)
    while i < n:
        stx = buf[i]
        if stx == STX_V2 and i + 10 <= n:
            length, incompat = buf[i + 1], buf[i + 2]
            end = i + 10 + length + 2 + (13 if incompat & _SIGNED else 0)
            if end > n:
                return
            msg_id = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
            yield Frame(msg_id, buf[i + 5], buf[i + 6], buf[i + 10 : i + 10 + length], buf[i:end])
            i = end
        elif stx == STX_V1 and i + 6 <= n:
            length = buf[i + 1]
            end = i + 6 + length + 2
            if end > n:
                return
            yield Frame(buf[i + 5], buf[i + 3], buf[i + 4], buf[i + 6 : i + 6 + length], buf[i:end])
            i = end
        else:
            i += 1


def command_ack(payload: bytes) -> tuple[int, int]:
    """(command, result) of a COMMAND_ACK payload; MAVLink 2 trims trailing zero bytes."""
    command, result = struct.unpack_from("<HB", payload.ljust(3, b"\0"))
    return command, result
