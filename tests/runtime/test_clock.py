"""The sim clock drives timers: a 10 Hz timer ticks 10 times per simulated second."""

import asyncio

import pytest

from runtime import Node, keys
from runtime.messages import Clock, Time
from runtime.testing import free_tcp_endpoint, loopback_config

pytestmark = pytest.mark.timeout(30)


def test_sim_clock_drives_a_periodic_timer_faster_than_real_time():
    ep = free_tcp_endpoint()

    async def go():
        async with (
            Node.open(loopback_config(listen=[ep]), name="sim") as sim,
            Node.open(loopback_config(connect=[ep], clock="sim"), name="svc") as svc,
        ):
            await asyncio.sleep(0.3)
            pub = sim.publisher(keys.sim_clock("bw"), Clock, block=True)
            ticks: list[float] = []

            async def timer():
                async for t in svc.clock.every(0.1):
                    ticks.append(t)

            task = asyncio.create_task(timer())
            t = 1000.0
            loop = asyncio.get_running_loop()
            start = loop.time()
            # 3 simulated seconds in 1 ms steps of sim time, published as fast as the loop allows
            while t < 1003.0:
                t += 0.01
                pub.put(Clock(time=Time.from_seconds(t), rate=10.0))
                await asyncio.sleep(0.002)
            await asyncio.sleep(0.2)
            task.cancel()
            wall = loop.time() - start
            assert svc.clock.is_sim
            assert abs(svc.clock.now() - t) < 0.02
            assert 28 <= len(ticks) <= 31, ticks
            steps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
            assert all(0.09 <= s <= 0.11 for s in steps), steps
            assert wall < 3.0  # sim time ran faster than the wall clock

    asyncio.run(go())
