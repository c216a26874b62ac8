"""The UAV machine's W wall: its slots, put in the W pose perception reports, are the world's
scoring slots (same blueprint, same spacing, every segment at its own heading)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsm.uav import UavMissionConfig, at_wall, track_at, uav_slots
from services.sim.geometry import yaw_of
from services.sim.layout import uav_wall_polyline, uav_wall_slots
from services.vocab import UAV_WALL_HEIGHT, BrickType

pytestmark = pytest.mark.timeout(30)

BLUEPRINT = [
    "R B G R G R R B G R G R R R G R G R R R B",  # top layer first
    "B R R G R R G R R G B G R R B R R R G R G",
]


@pytest.mark.parametrize("w_pose", [(8.0, 12.0, 0.0), (8.435, 12.316, -0.139), (-3.0, 5.0, 2.5)])
def test_the_machines_slots_in_the_seen_w_pose_are_the_worlds_slots(w_pose) -> None:
    layers = [[BrickType(t) for t in line.split()] for line in reversed(BLUEPRINT)]
    world = {sid: (t, T) for sid, t, T in uav_wall_slots(uav_wall_polyline(w_pose), layers,
                                                         UAV_WALL_HEIGHT)}  # fmt: skip
    wall = [w_pose[0], w_pose[1], UAV_WALL_HEIGHT, w_pose[2]]
    slots = uav_slots(UavMissionConfig(blueprint=BLUEPRINT))
    assert len(slots) == 42  # segments 1-3, two layers; segment 4's orange is not the UAV's
    for s in slots:
        seg, layer, k = s["slot"].split(":")[1:]
        t, T = world[f"uav-L{layer}-S{seg}-{k}"]
        x, y, z, yaw = at_wall(wall, s["rel"])
        assert s["type"] == t.value
        assert math.dist((x, y, z), T[:3, 3]) < 2e-3, s
        assert abs(math.remainder(yaw - yaw_of(T), math.pi)) < 1e-3
    # bottom layer first, so nothing is built on air
    assert [s["rel"][2] for s in slots] == sorted(s["rel"][2] for s in slots)
    assert np.isclose(slots[0]["rel"][2], 0.1)


def test_a_brick_beside_its_slot_on_the_ground_is_not_seen_on_the_wall() -> None:
    slot = at_wall([8.0, 12.0, UAV_WALL_HEIGHT, 0.0], uav_slots(UavMissionConfig())[0]["rel"])
    on_wall = {"id": 1, "type": "R", "pose": [slot[0] + 0.05, slot[1], slot[2] + 0.02, 0.0]}
    fell = {"id": 2, "type": "R", "pose": [slot[0], slot[1] + 0.1, 0.1, 0.0]}
    assert track_at([on_wall], slot, "R")
    assert not track_at([fell], slot, "R")  # below it: it fell off (planar distance is 0.1 m)
    assert not track_at([on_wall], slot, "G")


def test_a_brick_tracked_a_little_below_the_ground_is_grasped_as_lying_on_it() -> None:
    from fsm.uav import grasp_height

    cfg = UavMissionConfig(home=[14.0, -8.0, 0.0, 0.0])
    assert grasp_height(0.1, cfg) == pytest.approx(0.15)  # 5 cm into the top face
    assert grasp_height(0.04, cfg) == pytest.approx(0.15)  # not 0.09: below the fence floor
    assert grasp_height(0.3, cfg) == pytest.approx(0.35)  # on another brick: as tracked
