"""Wall localisation from depth: RANSAC segments, the W's pose, and the geofence."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.camera import Intrinsics, render_rgbd
from services.sim.geometry import look_at, pose
from services.sim.layout import ArenaLayout, uav_wall_polyline
from services.sim.scenes import uav_wall_view
from services.sim.world import Box
from services.uav_perception.camera import CameraModel
from services.uav_perception.wall import localise_wall, project_goal, w_model
from services.uav_perception.wall_lines import DepthView, LineParams, fit_segments
from services.vocab import UAV_WALL_DEPTH, UAV_WALL_HEIGHT


def fold(angle: float) -> float:
    """An angle modulo pi (a brick is symmetric), in [-pi/2, pi/2)."""
    return float((angle + np.pi / 2) % np.pi - np.pi / 2)


pytestmark = pytest.mark.timeout(60)

K = Intrinsics()
CAM = CameraModel(K.width, K.height, K.fx, K.fy, K.cx, K.cy)


def _truth(segments) -> tuple[np.ndarray, float]:
    pts = np.array([segments[0][0]] + [b for _, b in segments])
    a, b = segments[0]
    return pts.mean(axis=0), float(np.arctan2(b[1] - a[1], b[0] - a[0]) + np.pi / 4)


def test_w_model_matches_the_arena_layout() -> None:
    sim = np.array(uav_wall_polyline((0.0, 0.0, 0.0)))
    assert np.allclose(w_model(), sim)
    # Segments 0 and 2 are parallel and 4 m apart, as the paper's update rule expects.
    (a0, b0), (a2, _) = w_model()[0], w_model()[2]
    u = (b0 - a0) / np.linalg.norm(b0 - a0)
    d = a2 - a0
    assert abs(u[0] * d[1] - u[1] * d[0]) == pytest.approx(4.0)


def test_ransac_splits_points_into_the_segments_they_lie_on() -> None:
    rng = np.random.default_rng(0)
    a = np.stack([np.linspace(0, 4, 400), np.zeros(400)], axis=1)
    b = np.stack([np.full(300, 6.0), np.linspace(1, 4, 300)], axis=1)
    gap = np.stack([np.linspace(-4, -2.5, 150), np.zeros(150)], axis=1)  # same line, 2 m gap
    pts = np.concatenate([a, b, gap]) + rng.normal(0, 0.02, (850, 2))
    segs = fit_segments(pts, np.zeros(850, int), LineParams(), rng)
    lengths = sorted(round(s.length, 1) for s in segs)
    assert lengths == [1.5, 3.0, 4.0]


@pytest.mark.parametrize("seed", [0, 3])
def test_wall_pose_from_a_rendered_view_is_within_10_cm(seed: int) -> None:
    scene, T = uav_wall_view(seed)
    _, depth = render_rgbd(scene, T, K, seed)
    est = localise_wall([DepthView(depth, CAM, T)], ArenaLayout().uav_wall, scene.geofence)
    assert est.pose is not None, dict(est.reasons)
    centre, yaw = _truth(scene.uav_wall_segments)
    assert np.hypot(est.pose[0] - centre[0], est.pose[1] - centre[1]) < 0.10
    assert abs(fold(est.pose[2] - yaw)) < np.deg2rad(2.0)
    assert abs(est.ground_z) < 0.03


def test_w_behind_the_netting_is_never_accepted() -> None:
    scene, _ = uav_wall_view(1)
    hy = 0.5 * scene.arena_size[1]
    centre = (2.0, hy + 3.5, 0.0)
    for k, (a, b) in enumerate(uav_wall_polyline(centre)):
        c = 0.5 * (a + b)
        size = np.array([np.linalg.norm(b - a), UAV_WALL_DEPTH, UAV_WALL_HEIGHT])
        yaw = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        scene.boxes.append(Box(f"fake-{k}", "uav_wall", pose(c[0], c[1], 0.85, yaw), size))
    T = look_at(np.array([2.0, hy - 2.5, 2.5]), np.array([2.0, hy + 3.5, 1.2]))
    _, depth = render_rgbd(scene, T, K, 1)
    view = [DepthView(depth, CAM, T)]
    est = localise_wall(view, centre, scene.geofence)
    assert est.pose is None
    assert est.reasons["segment_outside_geofence"] >= 1
    # The same view without a geofence would have been taken for the wall.
    assert localise_wall(view, centre, None).pose is not None


def test_goal_is_projected_onto_the_detected_segment() -> None:
    seg = (np.array([0.0, 0.0]), np.array([4.0, 0.0]))
    assert np.allclose(project_goal(np.array([1.0, 0.3]), seg), [1.0, 0.0])
    assert np.allclose(project_goal(np.array([9.0, 1.0]), seg), [4.0, 0.0])


def test_a_carried_brick_filling_the_down_view_does_not_hide_the_wall_from_the_side_views() -> None:
    """Carrying a brick to the wall, the down camera sees little but the brick 0.3 m below it
    (its depth once made the 'ground' 4.8 m up, so no point was in the wall's band); the side
    cameras, 45 deg down, see the W."""
    from services.sim.scenes import arena
    from services.sim.sensors import mount_matrix

    scene = arena(0)
    T_body = pose(3.97, 11.5, 5.2, -0.924)  # 3 m over a first-layer slot of segment 1
    held = next(b for b in scene.bricks if b.id.startswith("uav-R"))
    held.pose, held.status = T_body @ pose(0.0, 0.0, -0.5), "held"
    mounts = {"down": [0, 0, -0.1, np.pi, 0, 0], "left": [0, 0.1, -0.1, -0.75 * np.pi, 0, 0],
              "right": [0, -0.1, -0.1, -0.75 * np.pi, 0, np.pi]}  # fmt: skip
    views = {}
    for name, m in mounts.items():
        T = T_body @ mount_matrix(m, name)
        views[name] = DepthView(render_rgbd(scene, T, K, 0)[1], CAM, T)
    est = localise_wall(list(views.values()), ArenaLayout().uav_wall, scene.geofence,
                        down=views["down"])  # fmt: skip
    assert est.pose is not None, dict(est.reasons)
    assert est.ground_z == pytest.approx(0.0, abs=0.15)
    centre, yaw = _truth(scene.uav_wall_segments)
    assert np.hypot(*(np.array(est.pose[:2]) - centre)) < 0.1
    assert abs(fold(est.pose[2] - fold(yaw))) < np.radians(3.0)
