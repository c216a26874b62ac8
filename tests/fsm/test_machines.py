"""Both machines finish their missions, survive a kill in every state, and take every fallback."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from fsm.machine import leaf_names
from fsm.testbed.inproc import UAV_RATES, UGV_RATES, aio, check, make_world, run_life
from fsm.uav import UavMachine
from fsm.ugv import UgvMachine

pytestmark = pytest.mark.timeout(60)
RATES = {"ugv": UGV_RATES, "uav": UAV_RATES}
SEED = {"ugv": 4, "uav": 2}  # missions whose faults take every state of the table
UGV_STATES = [s for s in leaf_names(UgvMachine.GROUPS) if s not in ("idle", "failed")]
UAV_STATES = [s for s in leaf_names(UavMachine.GROUPS) if s not in ("idle", "failed")]


def _clean(result: dict) -> None:
    assert result["wall_complete"], result
    assert (result["bricks_lost"], result["bricks_duplicated"], result["bricks_placed_twice"]) == (
        0,
        0,
        0,
    ), result


@pytest.mark.parametrize("robot", ["ugv", "uav"])
@aio
async def test_the_test_mission_visits_every_state(robot: str, tmp_path: Path) -> None:
    world, visited = make_world(robot, SEED[robot], RATES[robot]), []
    final, m = await run_life(robot, world, tmp_path / "m.db", visited=visited)
    assert final == "done"
    _clean(check(world, tmp_path / "m.db", robot))
    states = UGV_STATES if robot == "ugv" else UAV_STATES
    states = [
        s for s in states if robot == "ugv" or not s.startswith("recover.")
    ]  # after kills only
    assert sorted(set(states) - set(visited)) == []


@pytest.mark.parametrize("robot", ["ugv", "uav"])
@aio
async def test_killed_on_entering_every_state_the_missions_still_finish(
    robot: str, tmp_path: Path
) -> None:
    """Each life dies on entering a state no earlier life died in (right after committing it);
    every mission still finishes and its store matches the world, until every state is done."""
    todo = set(UGV_STATES if robot == "ugv" else UAV_STATES)
    for mission in range(6):
        world, db = (
            make_world(robot, SEED[robot] + mission, RATES[robot]),
            tmp_path / f"m{mission}.db",
        )
        lives = 0
        while True:
            final, m = await run_life(robot, world, db, kill_at=todo)
            if final != "killed":
                break
            todo.discard(m.killed_in)
            lives += 1
        assert final == "done", (mission, lives)
        _clean(check(world, db, robot))
        if not todo:
            break
    assert sorted(todo) == []


@pytest.mark.parametrize("robot", ["ugv", "uav"])
@aio
async def test_kills_mid_action_and_resets_lose_no_brick(robot: str, tmp_path: Path) -> None:
    """Kill right after an RPC changed the world (the store is one action behind), again and
    again, with MBZIRC resets in between; every mission still ends with the store right."""
    rng = random.Random(7)
    for mission in range(3):
        world, db = (
            make_world(robot, 100 + mission, None),
            tmp_path / f"m{mission}.db",
        )  # default faults
        for _ in range(12):
            final, _ = await run_life(robot, world, db, kill_after=rng.randint(1, 60))
            if final != "killed":
                break
            if rng.random() < 0.3:
                world.reset()
        final, _ = await run_life(robot, world, db)
        assert final == "done"
        _clean(check(world, db, robot))
