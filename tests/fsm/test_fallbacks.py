"""Each fallback path is reached when its fault is injected, and not without it; the mission
still finishes with the store matching the world."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsm.store import MissionStore
from fsm.testbed.inproc import UAV_CFG, UGV_CFG, aio, check, run_life
from fsm.testbed.uav_world import UavWorld
from fsm.testbed.ugv_world import UgvWorld

pytestmark = pytest.mark.timeout(60)

UGV_FAULTS = [  # fault, rate, the (source state, event) it must lead to
    ("pick", 0.5, ("manipulation.check_contact", "not_held")),
    ("unusable", 0.3, ("fallback.retry_pick", "give_up")),
    ("pstop", 0.1, ("fallback.protective_stop", "cleared")),
    ("block", 0.4, ("manipulation.place", "blocked")),
    ("slip", 0.3, ("manipulation.verify_place", "missing")),
    ("marker", 0.5, ("perception.detect_marker", "no_marker")),
    ("bingrip", 0.5, ("manipulation.check_stored", "not_held")),
]
UAV_FAULTS = [
    ("grasp", 0.5, ("grasp.check_grasp", "missed")),
    ("lost", 0.4, ("grasp.descend", "lost_track")),
    ("drop", 0.3, ("transport.fly_to_wall", "dropped")),
    ("wall", 0.5, ("transport.find_segment", "lost")),
    ("geofence", 0.4, ("grasp.approach", "geofence")),
]


def _events(db: Path, robot: str) -> set[tuple[str, str]]:
    s = MissionStore.open(db, robot)
    try:
        return {(t.source, t.event) for t in s.transitions()}
    finally:
        s.close()


async def _mission(robot: str, world, tmp_path: Path, name: str) -> set[tuple[str, str]]:
    db = tmp_path / f"{name}.db"
    final, _ = await run_life(robot, world, db)
    assert final == "done"
    r = check(world, db, robot)
    assert r["wall_complete"] and (
        r["bricks_lost"],
        r["bricks_duplicated"],
        r["bricks_placed_twice"],
    ) == (0, 0, 0), r
    return _events(db, robot)


@pytest.mark.parametrize(("fault", "rate", "edge"), UGV_FAULTS)
@aio
async def test_ugv_fallback_is_taken_when_its_fault_is_injected(
    fault, rate, edge, tmp_path: Path
) -> None:
    faulty = UgvWorld(4, rates={fault: rate}, config=UGV_CFG)
    assert edge in await _mission("ugv", faulty, tmp_path, "faulty")
    clean = UgvWorld(4, rates={}, config=UGV_CFG)
    assert edge not in await _mission("ugv", clean, tmp_path, "clean")


@pytest.mark.parametrize(("fault", "rate", "edge"), UAV_FAULTS)
@aio
async def test_uav_fallback_is_taken_when_its_fault_is_injected(
    fault, rate, edge, tmp_path: Path
) -> None:
    faulty = UavWorld(4, rates={fault: rate}, config=UAV_CFG, drain=0.0)
    assert edge in await _mission("uav", faulty, tmp_path, "faulty")
    clean = UavWorld(4, rates={}, config=UAV_CFG, drain=0.0)
    assert edge not in await _mission("uav", clean, tmp_path, "clean")


@aio
async def test_uav_low_battery_returns_lands_swaps_and_goes_on(tmp_path: Path) -> None:
    world = UavWorld(4, rates={}, config=UAV_CFG, drain=6.0)
    edges = await _mission("uav", world, tmp_path, "drain")
    assert {
        ("fallback.low_battery", "return"),
        ("flight.land", "landed"),
        ("flight.swap_battery", "charged"),
    } <= edges
    assert world.battery > 0.25


@aio
async def test_uav_counts_failed_grasps(tmp_path: Path) -> None:
    world = UavWorld(4, rates={"grasp": 0.5}, config=UAV_CFG, drain=0.0)
    final, m = await run_life("uav", world, tmp_path / "g.db")
    assert final == "done" and m.ctx["counters"]["failed_grasps"] >= 1


@aio
async def test_a_full_disk_stops_the_machine_with_a_clear_error_and_the_last_state_kept(
    tmp_path: Path,
) -> None:
    from fsm.link import DirectLink
    from fsm.store import StoreError
    from fsm.ugv import UgvMachine

    db = tmp_path / "full.db"
    store = MissionStore.open(db, "ugv")
    world = UgvWorld(4, rates={}, config=UGV_CFG)
    entered: list[str] = []

    def fill_up(state: str) -> None:
        entered.append(state)
        if len(entered) == 40:  # the disk is full from here on
            pages = store._db.execute("PRAGMA page_count").fetchone()[0]
            store._db.execute(f"PRAGMA max_page_count = {pages}")

    m = UgvMachine(store, DirectLink(world.handlers(), world.topics()), UGV_CFG, on_enter=fill_up)
    with pytest.raises(StoreError, match="disk full while committing state"):
        await m.run()
    last = store.load()
    store.close()
    assert last.seq == len(entered) and last.state == entered[-1]  # nothing after the failure
    assert MissionStore.open(db, "ugv").load().state == last.state
