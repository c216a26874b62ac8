"""Revolution assembly and the UDP receiver, fed with encoded packets over loopback."""

from __future__ import annotations

import asyncio
import socket

import numpy as np
import pytest
import vlp16_synth as synth

from drivers.vlp16.assembler import Assembler
from drivers.vlp16.driver import Vlp16Error, Vlp16Receiver

pytestmark = pytest.mark.timeout(30)

HOST = "127.0.0.31"


def everything_ahead(az: float, laser: int) -> float:
    return 5.0  # a cylinder around the sensor: a return from every firing


def test_revolutions_are_cut_at_the_wrap_without_losing_or_repeating_firings() -> None:
    asm = Assembler()
    revs = []
    for i, pkt in enumerate(synth.packets(76 * 4, start_deg=123.0, scene=everything_ahead)):
        rev = asm.add(pkt, 100.0 + i * 1.327e-3)
        if rev is not None:
            revs.append(rev)
    assert len(revs) == 3  # the partial first turn is not emitted
    for rev in revs:
        az = rev.points["azimuth"]
        assert np.all(np.diff(az) > -np.pi)  # no wrap inside a revolution
        assert az.min() < np.radians(0.5) and az.max() > np.radians(359.5)
        # 600 rpm: 0.1 s a turn; time is relative to the first point.
        assert rev.points["time"][0] == 0.0
        assert rev.points["time"][-1] == pytest.approx(0.1, abs=0.001)
        # 16 lasers x firings in 0.1 s (one firing sequence every 55.296 us).
        assert len(rev.points) == pytest.approx(16 * 0.1 / 55.296e-6, abs=32)
    assert revs[1].stamp - revs[0].stamp == pytest.approx(0.1, abs=0.002)


def test_short_and_malformed_packets_are_counted_and_dropped() -> None:
    asm = Assembler()
    good = synth.packets(3)
    bad_flag = bytearray(good[1])
    bad_flag[100:102] = b"\x12\x34"
    for data in (good[0], b"\x00" * 512, good[1][:1000], bytes(bad_flag), good[2]):
        asm.add(data, 0.0)
    assert asm.stats.packets == 2
    assert asm.stats.dropped == {"wrong size": 2, "bad block flag": 1}


def test_receiver_refuses_to_bind_all_interfaces() -> None:
    with pytest.raises(Vlp16Error, match="refusing to bind '0.0.0.0'"):
        Vlp16Receiver(host="0.0.0.0")


def test_receiver_reports_a_busy_port_in_one_line() -> None:
    async def main() -> None:
        a = Vlp16Receiver(host=HOST, port=25011)
        await a.open()
        try:
            with pytest.raises(Vlp16Error, match=f"cannot bind udp {HOST}:25011"):
                await Vlp16Receiver(host=HOST, port=25011).open()
        finally:
            a.close()

    asyncio.run(main())


def test_receiver_assembles_revolutions_from_udp_on_port_2368() -> None:
    async def main() -> None:
        rx = Vlp16Receiver(host=HOST, port=2368)
        await rx.open()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            raw = synth.revolution_packets(2.2)
            for i, pkt in enumerate(raw):
                tx.sendto(pkt, (HOST, 2368))
                if i % 20 == 0:
                    await asyncio.sleep(0.001)  # let the loop drain the socket buffer
            tx.sendto(b"garbage", (HOST, 2368))
            rev = await rx.next(timeout=5.0)
            np.testing.assert_allclose(rev.points["x"], synth.WALL_X, atol=0.02)
            await asyncio.sleep(0.05)
            assert rx.stats.dropped["wrong size"] == 1
            with pytest.raises(Vlp16Error, match="no full revolution within 0.2 s"):
                await rx.next(timeout=0.2)
        finally:
            tx.close()
            rx.close()

    asyncio.run(main())


def test_receiver_ignores_packets_from_other_sources_when_told_the_sensor_address() -> None:
    async def main() -> None:
        rx = Vlp16Receiver(host=HOST, port=25012, sensor_host="127.0.0.39")
        await rx.open()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.bind(("127.0.0.38", 0))  # not the sensor
        try:
            for pkt in synth.packets(5):
                tx.sendto(pkt, (HOST, 25012))
            await asyncio.sleep(0.1)
            assert rx.foreign == 5 and rx.stats.packets == 0
        finally:
            tx.close()
            rx.close()

    asyncio.run(main())
