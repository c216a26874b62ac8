import numpy as np
import pytest

from services.sim.camera import Intrinsics, render_rgbd
from services.sim.geometry import look_at
from services.sim.scenes import ugv_wall_scene
from services.ugv_perception.marker import (
    MarkerAccumulator,
    detect_in_image,
    estimate_marker,
    project_to_ground,
)

pytestmark = pytest.mark.timeout(60)
K = Intrinsics()


def views(scene, targets, eye=(-1.5, -1.5, 2.0)):
    Tm = scene.ugv_marker_pose

    def at(x, y, z=0.0):
        return (Tm @ np.array([x, y, z, 1.0]))[:3]

    for k, t in enumerate(targets):
        T = look_at(at(*eye), at(*t))
        rgb, _ = render_rgbd(scene, T, K, seed=k)
        yield rgb, T


TARGETS = [(0.2, 0.2), (1.5, -0.2), (3.0, -0.2), (-0.2, 1.5), (-0.2, 3.0), (1.0, 1.0)]


@pytest.mark.parametrize("seed", [0, 5])
def test_marker_pose_from_accumulated_views(seed):
    scene = ugv_wall_scene(seed, n_built=0)
    acc = MarkerAccumulator(window=10.0)
    for k, (rgb, T) in enumerate(views(scene, TARGETS)):
        det = detect_in_image(rgb, K.matrix(), T)
        assert det.found, det.reason
        acc.add(float(k), det.ground_points)
    res = estimate_marker(acc.points())
    assert res.found, res.reason
    Tm = scene.ugv_marker_pose
    assert np.linalg.norm(res.pose[:2, 3] - Tm[:2, 3]) < 0.03
    assert res.line_dir @ Tm[:3, 0] > np.cos(np.deg2rad(1.0))  # x along the RGB arm


def test_one_view_of_one_arm_fails_the_side_check():
    scene = ugv_wall_scene(0, n_built=0)
    rgb, T = next(views(scene, [(3.0, -0.2)], eye=(3.0, -2.0, 1.5)))
    det = detect_in_image(rgb, K.matrix(), T)
    res = estimate_marker(det.ground_points)
    assert not res.found and "sides" in res.reason


def test_a_view_without_the_marker_finds_nothing():
    scene = ugv_wall_scene(0, n_built=0)
    T = look_at(scene.ugv_pile_pose[:3, 3] + [0, -4, 2], scene.ugv_pile_pose[:3, 3])
    rgb, _ = render_rgbd(scene, T, K)
    det = detect_in_image(rgb, K.matrix(), T)
    assert not det.found


def test_bad_image_gives_a_reason():
    det = detect_in_image(np.zeros((10, 10), np.float32), K.matrix(), np.eye(4))
    assert not det.found and "HxWx3 uint8" in det.reason
    assert not estimate_marker(np.zeros((0, 2))).found


def test_accumulator_forgets_after_the_window():
    acc = MarkerAccumulator(window=10.0)
    acc.add(0.0, np.ones((5, 2)))
    acc.add(11.0, np.zeros((3, 2)))
    assert len(acc.points()) == 3


def test_ground_projection_inverts_the_camera():
    T = look_at(np.array([0.0, 0.0, 2.0]), np.array([3.0, 1.0, 0.0]))
    p = np.array([[3.0, 1.0, 0.0], [2.0, -0.5, 0.0]])
    pc = (p - T[:3, 3]) @ T[:3, :3]
    uv = (pc @ K.matrix().T)[:, :2] / pc[:, 2:3]
    np.testing.assert_allclose(project_to_ground(uv, K.matrix(), T, 0.0), p[:, :2], atol=1e-6)
