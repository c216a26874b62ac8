"""kill -9 the real machine processes (over Zenoh, SQLite with fsync) at random moments and in
every state; every mission finishes and no brick is lost, duplicated or placed twice."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from fsm.testbed.campaign import campaign

pytestmark = pytest.mark.timeout(400)

# Short missions (the orange segment, a pile scan of two stops; four UAV bricks) and more
# faults, so that 50 kills reach (nearly) every state; the benchmark runs full missions.
SCAN = [[0.8, -0.3, 1.0, 0.0, 0.6, 0.0], [0.8, 0.3, 1.0, 0.0, 0.6, 0.0]]
UGV = dict(mission={"segments": ["orange"], "scan_poses": SCAN},
           rates={"unusable": 0.05, "pick": 0.2, "pstop": 0.03, "block": 0.15, "slip": 0.05,
                  "marker": 0.2, "bingrip": 0.1})  # fmt: skip
UAV = dict(mission={"bricks": 4}, rates={"grasp": 0.35, "lost": 0.1, "drop": 0.06, "wall": 0.2,
                                         "geofence": 0.05, "slip": 0.05})  # fmt: skip


def test_fifty_kills_per_machine_lose_no_brick(tmp_path: Path) -> None:
    async def both() -> list[dict]:
        return await asyncio.gather(
            campaign("ugv", 50, 1, tmp_path / "ugv", log=lambda m: None, **UGV),
            campaign("uav", 50, 2, tmp_path / "uav", log=lambda m: None, **UAV),
        )

    for r in asyncio.run(both()):
        assert r["kills"] >= 50, r
        assert r["missions_failed"] == 0, r["problems"]
        assert r["missions_completed"] >= 1
        assert (r["bricks_lost"], r["bricks_duplicated"], r["bricks_placed_twice"]) == (0, 0, 0), r[
            "problems"
        ]
        assert r["restart_samples"] > 10
        # Kills are timed by the machine's own pace, so coverage varies from run to run: only
        # the fault paths (entered when the seeded world injects that fault) may be missed here.
        # test_machines kills in every state deterministically.
        missed = r["states_never_killed"]
        assert len(missed) <= 4, missed
        # (and the recovery states that only a kill leaving a brick unaccounted for reaches, and
        # a mission's last states: when the kill budget is spent before a mission gets there,
        # nothing kills it in them; the UGV's pile scan makes its lives long)
        conditional = ("fallback.", "recover.check_wall", "recover.check_pile")
        last = ("done", "locomotion.drive_to_start")
        assert all(s.startswith(conditional) or s.endswith("swap_battery") or s in last
                   for s in missed), missed  # fmt: skip
        print(
            r["robot"],
            "never killed in:",
            r["states_never_killed"],
            "restart p50",
            r["restart_ms_p50"],
        )
