"""VLP-16 UDP receiver: datagrams on the configured address -> full revolutions.

The socket binds to the address from config (on the robot, the host's address on the sensor's
subnet; 127.0.0.x in tests and simulation), never to all interfaces by default. Datagrams are
handled on the event loop thread (a check of a few bytes each; the batch decode runs once per
revolution), revolutions go into a small queue that keeps the newest.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable

from drivers.vlp16.assembler import Assembler, Revolution, Stats
from runtime.errors import DeviceError


class Vlp16Error(DeviceError):
    """The VLP-16 socket could not be opened, or the sensor went silent."""


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, rx: Vlp16Receiver) -> None:
        self.rx = rx

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.rx._on_datagram(data, addr)


class Vlp16Receiver:
    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 2368,
        clock: Callable[[], float] | None = None,
        sensor_host: str | None = None,
        queue_size: int = 2,
    ) -> None:
        if host in ("0.0.0.0", ""):
            raise Vlp16Error(
                f"vlp16: refusing to bind {host!r} (all interfaces); give the host's address"
            )
        self.host, self.port = host, port
        self.sensor_host = sensor_host
        self.assembler = Assembler()
        self.foreign = 0  # datagrams from another source than sensor_host
        self.last_packet: float | None = None
        self._clock = clock or (lambda: asyncio.get_running_loop().time())
        self._queue: asyncio.Queue[Revolution] = asyncio.Queue(maxsize=queue_size)
        self._transport: asyncio.DatagramTransport | None = None
        self.revolutions_dropped = 0

    @property
    def stats(self) -> Stats:
        return self.assembler.stats

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            self._transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), local_addr=(self.host, self.port)
            )
        except OSError as e:
            raise Vlp16Error(
                f"vlp16: cannot bind udp {self.host}:{self.port}: {e.strerror}"
            ) from None
        if self.port == 0:
            self.port = self._transport.get_extra_info("sockname")[1]

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.sensor_host is not None and addr[0] != self.sensor_host:
            self.foreign += 1
            return
        now = self._clock()
        self.last_packet = now
        rev = self.assembler.add(data, now)
        if rev is None:
            return
        if self._queue.full():
            # A slow consumer gets the newest revolution, not a growing backlog.
            with contextlib.suppress(asyncio.QueueEmpty):
                self._queue.get_nowait()
                self.revolutions_dropped += 1
        self._queue.put_nowait(rev)

    async def next(self, timeout: float | None = None) -> Revolution:
        try:
            return await asyncio.wait_for(self._queue.get(), timeout)
        except TimeoutError:
            raise Vlp16Error(
                f"vlp16 {self.host}:{self.port}: no full revolution within {timeout:g} s "
                f"({self.stats.packets} packets, {self.stats.dropped_total} dropped)"
            ) from None

    async def __aiter__(self) -> AsyncIterator[Revolution]:
        while True:
            yield await self._queue.get()
