"""A tiny service that the process-level runtime tests launch with `brickwork run`."""

import asyncio

import msgspec

from runtime import Message, Service


class Tick(Message):
    __schema__ = "test.fixture.Tick"
    n: int
    t: float


class EchoConfig(msgspec.Struct, kw_only=True):
    period: float = 0.05
    stream: str = "echo/tick"


class Echo(Service):
    name = "echo"
    Config = EchoConfig

    async def setup(self) -> None:
        self.pub = self.node.publisher(self.node.key(self.config.stream), Tick)
        self.n = 0

    async def run(self) -> None:
        async for t in self.node.clock.every(self.config.period):
            self.n += 1
            self.pub.put(Tick(n=self.n, t=t))

    async def shutdown(self) -> None:
        print(f"echo shutdown after {self.n} ticks", flush=True)
        await asyncio.sleep(0)


class Echo2(Echo):
    name = "echo2"
