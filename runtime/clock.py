"""The node's clock: wall time on robots, `bw/sim/clock` in simulation and replay.

Services read time only through it, so the same code runs at 1x, 10x or from a recording.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator


class Clock:
    """Wall-clock time. `now()` in seconds since the epoch; `sleep` and `every` follow it."""

    is_sim = False

    def now(self) -> float:
        return time.time()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        await self.sleep(t - self.now())

    async def every(self, period: float) -> AsyncIterator[float]:
        """Yield the clock time every `period` seconds, without drift; late ticks are skipped."""
        if period <= 0:
            raise ValueError("period must be > 0")
        nxt = self.now() + period
        while True:
            await self.sleep_until(nxt)
            now = self.now()
            yield now
            nxt += period
            if nxt <= now:  # fell behind: skip missed ticks instead of bursting
                nxt = now + period - ((now - nxt) % period)


class SimClock(Clock):
    """Time driven by Clock messages: `update()` is called for each one (from the loop)."""

    is_sim = True

    def __init__(self, start: float | None = None) -> None:
        self._now = start
        self._changed = asyncio.Event()
        self.rate = 1.0

    @property
    def started(self) -> bool:
        return self._now is not None

    def now(self) -> float:
        return self._now if self._now is not None else 0.0

    def update(self, t: float, rate: float = 1.0) -> None:
        if self._now is None or t >= self._now:
            self._now = t
        else:  # time went backwards (a replay restarted with --loop): follow it
            self._now = t
        self.rate = rate
        self._changed.set()
        self._changed = asyncio.Event()

    async def wait_started(self) -> None:
        while self._now is None:
            await self._changed.wait()

    async def sleep(self, seconds: float) -> None:
        await self.wait_started()
        await self.sleep_until(self.now() + max(0.0, seconds))

    async def sleep_until(self, t: float) -> None:
        await self.wait_started()
        while self.now() < t:
            await self._changed.wait()
