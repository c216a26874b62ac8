import numpy as np
import pytest

from services.sim.lidar import Vlp16Sim
from services.sim.scenes import ugv_pile_scene
from services.ugv_perception.model import Scan, wrap, yaw_of
from services.ugv_perception.pile import PileParams, detect_pile

pytestmark = pytest.mark.timeout(60)


def far_scan(scene):
    """An upright scanner 7 m from the pile at 1.8 m, leaning 15 deg towards it."""
    Tp = scene.ugv_pile_pose
    eye = (Tp @ np.array([0.0, -7.0, 1.8, 1.0]))[:3]
    fwd = Tp[:3, 1].copy()
    z = np.cos(0.26) * np.array([0, 0, 1.0]) + np.sin(0.26) * fwd
    x = np.cross(np.cross(z, fwd), z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, eye
    return Scan.from_sensor(Vlp16Sim(scene, 0.03, seed=1).points(T), T), T


@pytest.mark.parametrize("seed", [0, 1])
def test_finds_the_ugv_pile_among_uav_pile_and_distractors(seed):
    scene = ugv_pile_scene(seed)
    scan, T = far_scan(scene)
    det = detect_pile(scan.points, scene.geofence, yaw_hint=float(yaw_of(scene.ugv_pile_pose)),
                      sensor_xy=T[:2, 3], near_xy=scene.ugv_pile_pose[:2, 3] + 0.3)  # fmt: skip
    assert det.found, det.reason
    assert np.linalg.norm(det.pose[:2, 3] - scene.ugv_pile_pose[:2, 3]) < 0.3
    assert abs(float(wrap(yaw_of(det.pose) - yaw_of(scene.ugv_pile_pose)))) < np.deg2rad(4)


def test_a_pile_of_the_wrong_size_is_not_found():
    scene = ugv_pile_scene(0)
    scan, _ = far_scan(scene)
    det = detect_pile(scan.points, scene.geofence, PileParams(expected_size=(12.0, 9.0)))
    assert not det.found
    assert "expected pile size" in det.reason


@pytest.mark.parametrize(
    "points, words",
    [
        (np.zeros((0, 3)), "finite points"),
        (np.full((500, 3), np.nan), "finite points"),
        (np.zeros((10,)), "shape"),
    ],
)
def test_bad_clouds_give_a_reason(points, words):
    det = detect_pile(points)
    assert not det.found and words in det.reason


def test_points_outside_the_geofence_are_ignored():
    scene = ugv_pile_scene(0)
    scan, _ = far_scan(scene)
    fence = np.array([[15.0, 20.0], [19.0, 20.0], [19.0, 24.0], [15.0, 24.0]])  # a far corner
    det = detect_pile(scan.points, fence)
    assert not det.found
