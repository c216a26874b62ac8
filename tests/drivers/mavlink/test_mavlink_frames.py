"""Frame splitting and URL checks of the peer's raw link."""

import struct

import pytest

from drivers.mavlink.frames import MSG_COMMAND_ACK, command_ack, split_frames
from drivers.mavlink.rawlink import parse_udp_url
from runtime import DeviceError

pytestmark = pytest.mark.timeout(10)


def v2(
    msg_id: int, payload: bytes, sys_id: int = 1, comp_id: int = 1, signed: bool = False
) -> bytes:
    head = bytes(
        [
            0xFD,
            len(payload),
            1 if signed else 0,
            0,
            7,
            sys_id,
            comp_id,
            msg_id & 0xFF,
            msg_id >> 8 & 0xFF,
            msg_id >> 16,
        ]
    )
    return head + payload + b"\x12\x34" + (bytes(13) if signed else b"")


def test_split_finds_each_frame_including_signed_and_v1():
    ack = v2(MSG_COMMAND_ACK, struct.pack("<HB", 176, 2))
    hb = v2(0, bytes(9), signed=True)
    v1 = bytes([0xFE, 2, 0, 9, 8, 30]) + b"ab" + b"\0\0"
    frames = list(split_frames(b"junk" + ack + hb + v1))
    assert [(f.msg_id, f.sys_id) for f in frames] == [(77, 1), (0, 1), (30, 9)]
    assert frames[0].raw == ack and frames[1].raw == hb


def test_command_ack_reads_trimmed_payload():
    assert command_ack(struct.pack("<HB", 21, 0)[:2]) == (21, 0)  # MAVLink 2 drops trailing zeros
    assert command_ack(struct.pack("<HB", 176, 2)) == (176, 2)


def test_truncated_frame_is_not_yielded():
    ack = v2(MSG_COMMAND_ACK, struct.pack("<HB", 176, 2))
    assert list(split_frames(ack[:-3])) == []


@pytest.mark.parametrize(
    "url", ["udp://:14540", "udpin://0.0.0.0:14540", "udpout://127.0.0.1", "serial:///dev/x"]
)
def test_bad_or_all_interfaces_url_is_refused(url):
    with pytest.raises(DeviceError, match="mavlink url"):
        parse_udp_url(url)
