"""Dynamixel Protocol 2.0 framing: CRC-16, byte stuffing, packet build and parse.

Written from the ROBOTIS Protocol 2.0 e-Manual (emanual.robotis.com/docs/en/dxl/protocol2/).
The driver itself talks through dynamixel-sdk; this module exists for the emulator, which
must produce byte streams the SDK accepts, and for tests that check the SDK's own bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
STATUS = 0x55

PING = 0x01
READ = 0x02
WRITE = 0x03
REBOOT = 0x08
SYNC_READ = 0x82
SYNC_WRITE = 0x83

# Status-packet error byte (Protocol 2.0): bit 7 is the alert flag (the Hardware Error
# Status register is non-zero); the low 7 bits hold one error number.
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07
ALERT = 0x80


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray) -> int:
    """CRC-16 with polynomial 0x8005, init 0, not reflected (the one Protocol 2.0 uses)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in the part after the header (instruction + params)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            i += 1  # skip the stuffed 0xFD
        i += 1
    return bytes(out)


def build(
    dxl_id: int, instruction: int, params: bytes = b"", *, corrupt_crc: bool = False
) -> bytes:
    """A complete packet: header, ID, length, instruction, stuffed params, CRC."""
    # The stuffing scan starts at the instruction byte; ID/length can't form FF FF FD with it
    # because the header ends in 00 and the ID is at most 0xFE.
    body = stuff(bytes([instruction]) + params)
    length = len(body) + 2
    head = HEADER + bytes([dxl_id, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    if corrupt_crc:
        crc ^= 0xA5A5
    return head + body + bytes([crc & 0xFF, crc >> 8])


def status(dxl_id: int, error: int, params: bytes = b"", *, corrupt_crc: bool = False) -> bytes:
    return build(dxl_id, STATUS, bytes([error]) + params, corrupt_crc=corrupt_crc)


@dataclass(frozen=True)
class Packet:
    dxl_id: int
    instruction: int
    params: bytes
    crc_ok: bool


class Parser:
    """Incremental parser: feed bytes, take complete packets. Garbage before a header is skipped."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        self._buf.extend(data)
        packets: list[Packet] = []
        while True:
            start = self._buf.find(HEADER)
            if start < 0:
                # Keep a possible partial header at the end.
                del self._buf[: max(0, len(self._buf) - 3)]
                return packets
            del self._buf[:start]
            if len(self._buf) < 7:
                return packets
            length = self._buf[5] | (self._buf[6] << 8)
            total = 7 + length
            if length < 3 or length > 1024:
                del self._buf[:1]  # not a real header; resync
                continue
            if len(self._buf) < total:
                return packets
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            body = unstuff(raw[7:-2])
            packets.append(Packet(raw[4], body[0], body[1:], crc16(raw[:-2]) == crc))


def u32(value: int) -> bytes:
    return (value & 0xFFFFFFFF).to_bytes(4, "little")


def signed(raw: int, size: int) -> int:
    """Two's complement of an unsigned register value of `size` bytes."""
    bits = 8 * size
    return raw - (1 << bits) if raw & (1 << (bits - 1)) else raw
