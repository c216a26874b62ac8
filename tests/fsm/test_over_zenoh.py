"""A machine drives the simulated robot over real Zenoh sessions on loopback and publishes every
committed state on bw/<robot>/fsm/state."""

from __future__ import annotations

import asyncio
import random
from pathlib import Path

import msgspec
import pytest

from fsm.interfaces import FSM_STATE, MachineState
from fsm.link import NodeLink
from fsm.store import MissionStore
from fsm.testbed.audit import audit
from fsm.testbed.campaign import free_port
from fsm.testbed.serve import NewWorld, Testbed
from fsm.testbed.ugv_world import PILE_STOCK, stock_rows
from fsm.uav import UavMachine, UavMissionConfig
from fsm.ugv import UgvMachine, UgvMissionConfig
from runtime import Node
from runtime.testing import loopback_config

pytestmark = pytest.mark.timeout(60)
HOST = "127.0.0.61"


@pytest.mark.parametrize("robot", ["ugv", "uav"])
def test_a_mission_over_zenoh_publishes_each_transition(robot: str, tmp_path: Path) -> None:
    machine_cls, cfg = (
        (UgvMachine, UgvMissionConfig(segments=["orange"], pile_rows=stock_rows(PILE_STOCK)))
        if robot == "ugv"
        else (UavMachine, UavMissionConfig(bricks=2))
    )
    ep = f"tcp/{HOST}:{free_port(HOST, random.Random())}"

    async def go() -> None:
        async with Node.open(loopback_config(listen=[ep], robot=robot), name="bed") as a:
            first = NewWorld(seed=1, truth="", mission=msgspec.json.encode(cfg).decode())
            bed = Testbed(a, robot, first)
            bed.serve()
            topics = a.spawn(bed.publish_topics())
            sub = a.subscribe(a.key(FSM_STATE), MachineState, maxsize=100000)
            async with Node.open(
                loopback_config(listen=[], connect=[ep], robot=robot), name="m"
            ) as b:
                await asyncio.sleep(0.3)
                store = MissionStore.open(tmp_path / "m.db", robot)
                pub = b.publisher(b.key(FSM_STATE), MachineState, block=True)
                m = machine_cls(store, NodeLink(b, 5.0), cfg, publish=pub.put)
                assert await m.run() == "done"
                r = audit(bed.world.snapshot(), store.bricks())
                assert r["wall_complete"] and r["bricks_lost"] == 0
                log = store.transitions()
                store.close()
                got = []
                while len(got) < len(log):
                    got.append(await sub.recv(timeout=3.0))
                assert [(g.seq, g.state, g.event) for g in got] == [
                    (t.seq, t.dest, t.event) for t in log
                ]
                assert got[-1].state == "done" and got[0].robot == robot
            topics.cancel()

    asyncio.run(go())
