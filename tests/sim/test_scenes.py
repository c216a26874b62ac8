"""Scene generators: counts, perturbation bounds, determinism, and clear errors on bad scenes."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim import scenes
from services.sim.geometry import inv, pose, yaw_of
from services.sim.world import SceneError, SimBrick, validate
from services.vocab import UAV_STOCK, UGV_STOCK, BrickType

pytestmark = pytest.mark.timeout(60)


def poses(scene) -> np.ndarray:
    return np.array([b.pose for b in scene.bricks])


def test_the_arena_holds_45_ugv_and_46_uav_bricks_of_the_right_types():
    scene = scenes.ugv_pile_scene(0)
    for prefix, stock in (("ugv-", UGV_STOCK), ("uav-", UAV_STOCK)):
        got = [b.type for b in scene.bricks if b.id.startswith(prefix)]
        assert {t: got.count(t) for t in BrickType} == stock
    assert len(scene.uav_wall_segments) == 4
    for a, b in scene.uav_wall_segments:
        assert np.linalg.norm(b - a) == pytest.approx(4.0)
    assert scene.geofence.shape == (4, 2)


def test_same_seed_same_scene_other_seed_other_scene():
    a, b, c = scenes.ugv_pile_scene(7), scenes.ugv_pile_scene(7), scenes.ugv_pile_scene(8)
    assert [x.id for x in a.bricks] == [x.id for x in b.bricks]
    assert np.array_equal(poses(a), poses(b))
    assert not np.allclose(poses(a), poses(c))
    s1, T1 = scenes.uav_pile_view(3, 4.0)
    s2, T2 = scenes.uav_pile_view(3, 4.0)
    assert np.array_equal(T1, T2) and np.array_equal(poses(s1), poses(s2))


def test_pile_bricks_are_perturbed_within_5_cm_and_10_degrees():
    from services.sim.layout import ArenaLayout, pile_slots

    layout = ArenaLayout()
    scene = scenes.ugv_pile_scene(11)
    nominal = pile_slots(layout.ugv_rows, layout.row_gap)
    ugv = [b for b in scene.bricks if b.id.startswith("ugv-")]
    T_pile = scene.ugv_pile_pose
    shifts, yaws = [], []
    for b, (t, T_nom) in zip(ugv, nominal, strict=True):
        assert b.type == t
        local = inv(T_pile) @ b.pose
        shifts.append(np.linalg.norm(local[:2, 3] - T_nom[:2, 3]))
        yaws.append(abs(np.rad2deg(yaw_of(local))))
        assert local[2, 3] == pytest.approx(0.1)
    assert max(shifts) <= 0.05 + 1e-9 and max(yaws) <= 10.0 + 1e-9
    assert np.mean(shifts) > 0.01 and np.mean(yaws) > 1.0  # really perturbed


def test_n_bricks_keeps_a_mix_of_types_and_leaves_the_uav_pile_alone():
    small = scenes.ugv_pile_scene(2, n_bricks=6)
    ugv = [b for b in small.bricks if b.id.startswith("ugv-")]
    assert len(ugv) == 6 and len({b.type for b in ugv}) == 4
    full = scenes.ugv_pile_scene(2)
    uav = lambda s: poses(s)[[b.id.startswith("uav-") for b in s.bricks]]  # noqa: E731
    assert np.array_equal(uav(small), uav(full))


def test_partly_built_wall_stands_on_the_marker_in_build_order():
    scene = scenes.ugv_wall_scene(4, n_built=12)
    placed = [b for b in scene.bricks if b.status == "placed"]
    assert len(placed) == 12
    M = inv(scene.ugv_marker_pose)
    for b in placed:
        local = M @ b.pose
        assert -0.45 < local[0, 3] < 3.65 and -0.45 < local[1, 3] < 3.65
        assert local[2, 3] == pytest.approx(0.1) or local[2, 3] == pytest.approx(0.3)
    assert sum((M @ b.pose)[2, 3] > 0.2 for b in placed) == 3  # layer 0 has 9 bricks
    assert sum(s[0].startswith("ugv-") for s in scene.slots) == 45
    assert sum(s[0].startswith("uav-") for s in scene.slots) == 46


def test_uav_views_look_at_their_targets():
    scene, T = scenes.uav_pile_view(1, 5.0)
    assert T[2, 3] == pytest.approx(5.0)
    assert T[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.99  # optical axis down
    assert np.linalg.norm(T[:2, 3] - scene.uav_pile_pose[:2, 3]) < 0.6
    scene, T = scenes.uav_wall_view(1)
    a, b = scene.uav_wall_segments[1]
    to_wall = np.append(0.5 * (a + b), 1.2) - T[:3, 3]
    assert T[:3, 2] @ to_wall / np.linalg.norm(to_wall) > 0.99


def test_scan_pose_puts_the_sensor_beside_the_pile_looking_at_it():
    scene = scenes.ugv_pile_scene(1)
    T = scenes.ugv_scan_pose(scene, "pile")
    assert T[2, 3] == pytest.approx(2.3)
    to_pile = scene.ugv_pile_pose[:3, 3] - T[:3, 3]
    assert T[:3, 0] @ to_pile > 0  # sensor x (azimuth 0) points at the pile
    with pytest.raises(SceneError, match="unknown scan target 'roof'"):
        scenes.ugv_scan_pose(scene, "roof")


def test_bad_scenes_get_a_clear_error():
    scene = scenes.ugv_pile_scene(0, n_bricks=3)
    outside = scene.copy()
    outside.bricks[0].pose = pose(30.0, 0.0, 0.1)
    with pytest.raises(
        SceneError, match=r"brick ugv-\w-\d+ at \(30.00, 0.00\) lies outside the 40 x 50 m arena"
    ):
        validate(outside)
    overlap = scene.copy()
    overlap.bricks[1].pose = overlap.bricks[0].pose.copy()
    with pytest.raises(SceneError, match="overlap"):
        validate(overlap)
    dup = scene.copy()
    dup.bricks.append(SimBrick(dup.bricks[0].id, BrickType.RED, pose(0, 0, 0.1)))
    with pytest.raises(SceneError, match="duplicate brick id"):
        validate(dup)
    with pytest.raises(SceneError, match="n_built must be in 0..45"):
        scenes.ugv_wall_scene(0, n_built=46)
    with pytest.raises(SceneError, match="camera height"):
        scenes.uav_pile_view(0, -1.0)
