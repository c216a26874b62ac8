"""In-process missions for tests: a world, a store, a machine and simulated kills (no Zenoh)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fsm.link import DirectLink
from fsm.machine import MachineFailed
from fsm.store import MissionStore
from fsm.testbed.audit import audit
from fsm.testbed.uav_world import UavWorld
from fsm.testbed.ugv_world import UgvWorld, stock_rows
from fsm.uav import UavMachine, UavMissionConfig
from fsm.ugv import UgvMachine, UgvMissionConfig

# The whole table in a tenth of the time; one failed pick skips a brick, so that a short
# mission reaches skip_brick (with more attempts the other bricks are tried first).
UGV_STOCK = {"O": 24, "R": 4, "G": 2, "B": 2}
UGV_CFG = UgvMissionConfig(segments=["orange"], max_attempts=1, pile_rows=stock_rows(UGV_STOCK))
UAV_CFG = UavMissionConfig(bricks=3)
UGV_RATES = {
    "unusable": 0.1,
    "pick": 0.3,
    "pstop": 0.04,
    "block": 0.2,
    "slip": 0.1,
    "marker": 0.3,
    "bingrip": 0.2,
}
UAV_RATES = {"grasp": 0.4, "lost": 0.15, "drop": 0.1, "wall": 0.3, "geofence": 0.08, "slip": 0.1}


class Killed(Exception):
    """Stands for SIGKILL: the machine stops dead, nothing after this point is committed."""


class KillingLink(DirectLink):
    """Kills the machine right after the n-th RPC changed the world, before it is answered."""

    def __init__(self, *a: Any, kill_after: int = 0, **kw: Any) -> None:
        super().__init__(*a, **kw)
        self.kill_after = kill_after
        self.fired = False

    async def call(
        self, key: str, request: Any, resp_type: Any, *, timeout: float | None = None
    ) -> Any:
        resp = await super().call(key, request, resp_type, timeout=timeout)
        if self.kill_after and len(self.calls) == self.kill_after:
            self.fired = True
            raise Killed(key)
        return resp


def make_world(robot: str, seed: int, rates: dict[str, float] | None = None) -> Any:
    if robot == "ugv":
        return UgvWorld(seed, rates=rates, config=UGV_CFG)
    return UavWorld(seed, rates=rates, config=UAV_CFG, drain=4.0)  # a battery swap per mission


async def run_life(robot: str, world: Any, db: Path, *, kill_at: str | set[str] | None = None, kill_after: int = 0,
                   visited: list[str] | None = None) -> tuple[str, Any]:  # fmt: skip
    """One life of a machine process: returns ("killed" or its final state, the machine)."""
    store = MissionStore.open(db, robot, durable=False)
    link = KillingLink(world.handlers(), world.topics(), kill_after=kill_after)

    died: list[str] = []

    def hook(state: str) -> None:
        if died:
            raise Killed(state)
        if visited is not None:
            visited.append(state)
        if state == kill_at or (isinstance(kill_at, set) and state in kill_at):
            died.append(state)
            raise Killed(state)

    machine = (UgvMachine(store, link, UGV_CFG, on_enter=hook) if robot == "ugv"
               else UavMachine(store, link, UAV_CFG, on_enter=hook))  # fmt: skip
    try:
        final = await machine.run()
    except (Killed, MachineFailed):
        if not (died or link.fired):
            raise
        final = "killed"
    finally:
        store.close()
    machine.killed_in = died[0] if died else None
    return final, machine


def check(world: Any, db: Path, robot: str) -> dict[str, Any]:
    store = MissionStore.open(db, robot)
    try:
        return audit(world.snapshot(), store.bricks())
    finally:
        store.close()


def aio(fn: Any) -> Any:
    """Run an async test body in its own event loop (no pytest-asyncio here)."""
    import asyncio
    import functools

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        return asyncio.run(fn(*args, **kwargs))

    return wrapper
