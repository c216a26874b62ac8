"""The emulator's framing agrees byte for byte with dynamixel-sdk's own packet code."""

from __future__ import annotations

import dynamixel_sdk as sdk
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.dynamixel import protocol as p

pytestmark = pytest.mark.timeout(60)


@given(st.binary(min_size=1, max_size=200))
@settings(max_examples=200, deadline=None)
def test_crc_matches_the_sdk_table(data: bytes) -> None:
    ph = sdk.PacketHandler(2.0)
    assert p.crc16(data) == ph.updateCRC(0, list(data), len(data))


def test_ping_packet_for_id_1_ends_in_the_known_crc() -> None:
    assert p.build(1, p.PING) == bytes.fromhex("FFFFFD0001030001194E")


@given(st.binary(max_size=64).map(lambda b: b + b"\xff\xff\xfd" + b))
@settings(max_examples=100, deadline=None)
def test_stuffing_matches_the_sdk_and_round_trips(params: bytes) -> None:
    ph = sdk.PacketHandler(2.0)
    length = len(params) + 3
    raw = [0xFF, 0xFF, 0xFD, 0x00, 1, length & 0xFF, length >> 8, p.WRITE, *params, 0, 0]
    stuffed = ph.addStuffing(raw)
    crc = ph.updateCRC(0, stuffed, len(stuffed) - 2)
    sdk_bytes = bytes(stuffed[:-2]) + bytes([crc & 0xFF, crc >> 8])
    assert p.build(1, p.WRITE, params) == sdk_bytes
    (pkt,) = p.Parser().feed(b"\x00\x12" + sdk_bytes)
    assert pkt.crc_ok and pkt.params == params and pkt.instruction == p.WRITE


def test_parser_flags_a_corrupt_crc_and_keeps_going() -> None:
    good = p.build(3, p.PING)
    bad = p.build(2, p.PING, corrupt_crc=True)
    pkts = p.Parser().feed(bad + good)
    assert [(k.dxl_id, k.crc_ok) for k in pkts] == [(2, False), (3, True)]


def test_parser_assembles_packets_split_across_reads() -> None:
    data = p.build(1, p.READ, bytes([0x63, 0x02, 4, 0]))
    parser = p.Parser()
    assert parser.feed(data[:5]) == []
    (pkt,) = parser.feed(data[5:])
    assert pkt.params == bytes([0x63, 0x02, 4, 0])
