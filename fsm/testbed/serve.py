"""Serve a simulated world on the real services' keys and types over Zenoh, plus control RPCs.

    python -m fsm.testbed.serve --robot ugv --listen tcp/127.0.0.60:27001 --truth truth.json

Control (under `<ns>/<robot>/testbed/rpc/`): `new_world` (fresh world from a seed), `reset`
(an MBZIRC reset), `arm_kill` (SIGKILL a pid right after the n-th next RPC has changed the
world but before it is answered: the worst moment for the store), `stats` (when the first
RPC after a given time arrived, to measure a machine's restart).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import signal
import time
from pathlib import Path
from typing import Any

from runtime import Message, Node
from runtime.testing import loopback_config


class NewWorld(Message):
    __schema__ = "bw.testbed.NewWorld"
    seed: int
    truth: str
    rates: str = ""  # JSON object of fault rates; empty = the world's defaults
    time_scale: float = 0.0
    mission: str = ""  # JSON of the machine's mission config (so both agree on the arena)


class ArmKill(Message):
    __schema__ = "bw.testbed.ArmKill"
    pid: int
    after_calls: int


class StatsQuery(Message):
    __schema__ = "bw.testbed.StatsQuery"
    after: float


class Stats(Message):
    __schema__ = "bw.testbed.Stats"
    first_call: float  # 0 if none
    calls: int


class Ok(Message):
    __schema__ = "bw.testbed.Ok"


def make_world(robot: str, req: NewWorld) -> Any:
    truth = Path(req.truth) if req.truth else None
    rates = json.loads(req.rates) if req.rates else None
    if robot == "ugv":
        import msgspec

        from fsm.testbed.ugv_world import UgvWorld
        from fsm.ugv import UgvMissionConfig

        cfg = msgspec.json.decode(req.mission, type=UgvMissionConfig) if req.mission else None
        return UgvWorld(req.seed, rates=rates, time_scale=req.time_scale, truth=truth, config=cfg)
    import msgspec

    from fsm.testbed.uav_world import UavWorld
    from fsm.uav import UavMissionConfig

    cfg = msgspec.json.decode(req.mission, type=UavMissionConfig) if req.mission else None
    return UavWorld(req.seed, rates=rates, time_scale=req.time_scale, truth=truth, config=cfg)


class Testbed:
    __test__ = False  # not a pytest test class, despite its name

    def __init__(self, node: Node, robot: str, first: NewWorld) -> None:
        self.node = node
        self.robot = robot
        self.world = make_world(robot, first)
        self.calls: list[float] = []
        self.kill_pid = 0
        self.kill_left = 0

    def serve(self) -> None:
        for key in self.world.handlers():
            self.node.serve(self.node.key(key), self._req_type(key), self._wrap(key))
        ctl = "testbed/rpc/"
        self.node.serve(self.node.key(ctl + "new_world"), NewWorld, self.new_world)
        self.node.serve(self.node.key(ctl + "reset"), Ok, self.reset)
        self.node.serve(self.node.key(ctl + "arm_kill"), ArmKill, self.arm_kill)
        self.node.serve(self.node.key(ctl + "stats"), StatsQuery, self.stats)

    def _req_type(self, key: str) -> type:
        return _resolve(self.world.handlers()[key])

    def _wrap(self, key: str) -> Any:
        async def handle(req: Any) -> Any:
            self.calls.append(time.time())
            resp = await self.world.handlers()[key](req)
            if self.kill_pid and self.kill_left > 0:
                self.kill_left -= 1
                if self.kill_left == 0:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(self.kill_pid, signal.SIGKILL)
                    self.kill_pid = 0
            return resp

        return handle

    async def publish_topics(self, period: float = 0.02) -> None:
        """The state topics the real services publish, from whichever world is current."""
        from fsm import interfaces as api

        types = api.UGV_TOPICS if self.robot == "ugv" else api.UAV_TOPICS
        pubs = {
            key: self.node.publisher(self.node.key(key), types[key]) for key in self.world.topics()
        }
        async for _ in self.node.clock.every(period):
            for key, make in self.world.topics().items():
                pubs[key].put(make())

    async def new_world(self, req: NewWorld) -> Ok:
        self.world = make_world(self.robot, req)
        self.calls.clear()
        return Ok()

    async def reset(self, req: Ok) -> Ok:
        self.world.reset()
        return Ok()

    async def arm_kill(self, req: ArmKill) -> Ok:
        self.kill_pid, self.kill_left = req.pid, req.after_calls
        return Ok()

    async def stats(self, req: StatsQuery) -> Stats:
        first = next((t for t in self.calls if t > req.after), 0.0)
        return Stats(first_call=first, calls=len(self.calls))


def _resolve(fn: Any) -> type:
    import typing

    return typing.get_type_hints(fn)["req"]


async def serve(robot: str, listen: str, first: NewWorld) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    cfg = loopback_config(listen=[listen], robot=robot)
    async with Node.open(cfg, name="testbed") as node:
        bed = Testbed(node, robot, first)
        bed.serve()
        pub_task = node.spawn(bed.publish_topics(), name="topics")
        parent = os.getppid()

        async def orphaned() -> None:  # the campaign died without stopping us: stop too
            while os.getppid() == parent:
                await asyncio.sleep(0.5)
            stop.set()

        node.spawn(orphaned(), name="parent watch")
        print("ready", flush=True)
        await stop.wait()
        pub_task.cancel()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=["ugv", "uav"], required=True)
    ap.add_argument("--listen", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--truth", default="")
    ap.add_argument("--time-scale", type=float, default=0.0)
    a = ap.parse_args()
    asyncio.run(
        serve(a.robot, a.listen, NewWorld(seed=a.seed, truth=a.truth, time_scale=a.time_scale))
    )


if __name__ == "__main__":
    main()
