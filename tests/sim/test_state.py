"""World rules: grasp, release, bricks come to rest on what is under them, scoring."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim import scenes
from services.sim.geometry import pose, yaw_of
from services.sim.scoring import ScoringConfig, score
from services.sim.state import WorldState
from services.sim.world import SceneError

pytestmark = pytest.mark.timeout(60)

HANG = pose(0.0, 0.0, -0.4)  # UAV magnet 0.4 m under the frame


def uav_world(seed: int = 0):
    scene, _ = scenes.uav_wall_view(seed)
    w = WorldState(scene)
    w.set_tcp("uav_gripper", HANG)
    return w


def pick(w: WorldState, brick_id: str) -> None:
    b = w.scene.brick(brick_id)
    top = b.pose @ np.array([0.0, 0.0, 0.1, 1.0])
    w.set_robot_pose("uav", pose(top[0], top[1], top[2] + 0.4, yaw_of(b.pose)))
    ev = w.set_magnet("uav_gripper", True)
    assert ev is not None and ev.brick == brick_id and b.status == "held"


def carry_to(w: WorldState, x: float, y: float, z_bottom: float, yaw: float) -> None:
    """Move so the held brick's bottom is at z_bottom, centred at (x, y)."""
    w.set_robot_pose("uav", pose(x, y, z_bottom + 0.2 + 0.4, yaw))


def free_slot(w: WorldState, kind="R"):
    taken = {tuple(np.round(b.pose[:3, 3], 2)) for b in w.scene.bricks if b.status == "placed"}
    for sid, t, T in w.scene.slots:
        if (
            sid.startswith("uav-L0")
            and t.value == kind
            and tuple(np.round(T[:3, 3], 2)) not in taken
        ):
            return sid, T
    raise AssertionError("no free slot")


def a_pile_brick(w: WorldState, kind="R") -> str:
    return next(
        b.id
        for b in w.scene.bricks
        if b.id.startswith("uav-") and b.type.value == kind and b.status == "pile"
    )


def test_released_over_the_wall_a_brick_rests_on_it_placed_and_scores():
    w = uav_world()
    bid = a_pile_brick(w)
    pick(w, bid)
    sid, T = free_slot(w)
    carry_to(w, T[0, 3], T[1, 3], 1.7 + 0.15, yaw_of(T) + 0.05)
    held = w.scene.brick(bid)
    assert held.pose[2, 3] == pytest.approx(1.95, abs=1e-6)  # moved with the UAV
    ev = w.set_magnet("uav_gripper", False)
    assert ev.what == "placed" and held.status == "placed"
    assert held.pose[2, 3] == pytest.approx(1.8)
    assert abs(yaw_of(held.pose) - (yaw_of(T) + 0.05)) < 1e-9
    s = score(w.scene.bricks, w.scene.slots)
    assert s.matched[sid] == bid
    assert s.points >= 3


def test_released_over_open_ground_a_brick_lands_flat_and_is_dropped():
    w = uav_world()
    bid = a_pile_brick(w, "G")
    pick(w, bid)
    w.set_robot_pose("uav", pose(0.0, 5.0, 3.0, 0.3) @ pose(0, 0, 0, 0))
    ev = w.set_magnet("uav_gripper", False)
    b = w.scene.brick(bid)
    assert ev.what == "dropped" and b.status == "dropped"
    assert b.pose[2, 3] == pytest.approx(0.1)
    np.testing.assert_allclose(b.pose[:3, 2], [0, 0, 1], atol=1e-12)
    assert bid not in score(w.scene.bricks, w.scene.slots).matched.values()


def test_overhanging_the_wall_edge_a_brick_tips_off_onto_the_ground():
    w = uav_world()
    bid = a_pile_brick(w)
    pick(w, bid)
    a, b = w.scene.uav_wall_segments[2]
    mid = 0.5 * (a + b)
    u = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-u[1], u[0]])
    yaw = float(np.arctan2(u[1], u[0]))
    c = mid + normal * (0.175 + 0.05)  # centre 5 cm beyond the wall's side face
    carry_to(w, c[0], c[1], 1.75, yaw)
    ev = w.set_magnet("uav_gripper", False)
    brick = w.scene.brick(bid)
    assert ev.what == "dropped"
    assert brick.pose[2, 3] == pytest.approx(0.1)
    assert (brick.pose[:2, 3] - mid) @ normal > 0.175  # fell on the side it overhung


def test_a_brick_released_on_a_placed_brick_stacks_on_it():
    scene = scenes.ugv_wall_scene(2, n_built=9)  # layer 0 complete
    w = WorldState(scene)
    w.set_robot_pose("ugv", pose(0.0, 0.0))
    sid, t, T = scene.slots[9]  # first slot of layer 1: an orange brick
    bid = next(b.id for b in scene.bricks if b.type == t and b.status == "pile")
    tcp = pose(0, 0, 0.1) @ np.eye(4)
    b = scene.brick(bid)
    w.set_tcp("ugv_gripper", b.pose @ tcp)
    assert w.set_magnet("ugv_gripper", True).what == "grasped"
    w.set_tcp("ugv_gripper", T @ pose(0.01, 0.0, 0.15) @ tcp)
    ev = w.set_magnet("ugv_gripper", False)
    assert ev.what == "placed"
    assert b.pose[2, 3] == pytest.approx(0.3)
    assert score(scene.bricks, scene.slots).matched.get(sid) == bid


def test_a_brick_put_into_storage_travels_with_the_base():
    scene = scenes.ugv_pile_scene(3, n_bricks=4)
    w = WorldState(scene)
    base = pose(-12.0, -10.0, 0.0, 0.5)
    w.set_robot_pose("ugv", base)
    red = next(b for b in scene.bricks if b.type.value == "R" and b.id.startswith("ugv-"))
    grip = pose(0.0, 0.0, 0.1)
    w.set_tcp("ugv_gripper", np.linalg.inv(base) @ red.pose @ grip)
    w.set_magnet("ugv_gripper", True)
    bin0 = w.config.storage_bins[0]
    w.set_tcp("ugv_gripper", pose(bin0.x, bin0.y, bin0.floor_z + 0.4) @ grip)
    ev = w.set_magnet("ugv_gripper", False)
    assert ev.what == "stored" and red.status == "stored"
    moved = pose(5.0, 5.0, 0.0, -1.0)
    w.set_robot_pose("ugv", moved)
    local = np.linalg.inv(moved) @ red.pose
    np.testing.assert_allclose(local[:3, 3], [bin0.x, bin0.y, bin0.floor_z + 0.1], atol=1e-9)


def test_scoring_honours_the_position_and_yaw_tolerances():
    scene = scenes.ugv_wall_scene(5, n_built=3)
    placed = [b for b in scene.bricks if b.status == "placed"]
    strict = ScoringConfig(position_tolerance=0.05, yaw_tolerance_deg=5.0)
    assert len(score(scene.bricks, scene.slots, strict).matched) == 3
    placed[0].pose = placed[0].pose @ pose(0.07, 0.0, 0.0)
    placed[1].pose = placed[1].pose @ pose(0.0, 0.0, 0.0, np.deg2rad(8.0))
    placed[2].pose = placed[2].pose @ pose(0.0, 0.0, 0.0, np.pi)  # turned round: same brick
    s = score(scene.bricks, scene.slots, strict)
    assert set(s.unmatched_bricks) == {placed[0].id, placed[1].id}
    assert len(s.matched) == 1
    assert len(score(scene.bricks, scene.slots).matched) == 3  # default 10 cm / 10 deg


def test_unknown_robot_or_gripper_is_a_clear_error():
    w = uav_world()
    with pytest.raises(SceneError, match="unknown robot 'ufo'"):
        w.set_robot_pose("ufo", np.eye(4))
    with pytest.raises(SceneError, match="unknown gripper 'hand'"):
        w.set_magnet("hand", True)
    assert w.set_magnet("uav_gripper", True) is None  # nothing under the magnet


def test_an_energised_magnet_takes_the_brick_it_is_brought_onto_not_one_it_passes_over():
    w = uav_world()
    rid = a_pile_brick(w)
    b = w.scene.brick(rid)
    top = b.pose @ np.array([0.0, 0.0, 0.1, 1.0])
    yaw = yaw_of(b.pose)
    # switched on a metre above the brick: nothing within reach
    w.set_robot_pose("uav", pose(top[0], top[1], top[2] + 1.0 + 0.4, yaw))
    assert w.set_magnet("uav_gripper", True) is None
    assert w.set_robot_pose("uav", pose(top[0], top[1], top[2] + 0.2 + 0.4, yaw)) == []
    assert b.status == "pile"
    # down onto the face, the plate pushed 5 cm up its rods while the body goes on down: taken
    # in the same move (tcp given with the pose), the brick where it lay
    lift = 0.05
    evs = w.set_robot_pose(
        "uav",
        pose(top[0], top[1], top[2] - lift + 0.4, yaw),
        {"uav_gripper": pose(0, 0, -0.4 + lift)},
    )
    assert [(e.brick, e.what) for e in evs] == [(rid, "grasped")]
    assert b.status == "held" and w.holders["uav_gripper"].brick == rid
    np.testing.assert_allclose(b.pose[:3, 3], top[:3] - [0.0, 0.0, 0.1], atol=1e-9)
    # once released (magnet off) it is not taken again by being near
    w.set_magnet("uav_gripper", False)
    assert w.step() == [] and w.holders["uav_gripper"].brick is None
