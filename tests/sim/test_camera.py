"""The simulated RGB-D camera: colours and patches where poses say, depth equal to ray casting."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from services.sim import scenes
from services.sim.camera import Intrinsics, render, render_rgbd
from services.sim.geometry import inv, look_at
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(60)

K = Intrinsics()


@pytest.fixture(scope="module")
def pile_view():
    scene, T = scenes.uav_pile_view(4, 3.0)
    return scene, T, render(scene, T, K, seed=1)


def project(T_world_cam: np.ndarray, p_world: np.ndarray) -> tuple[int, int] | None:
    p = inv(T_world_cam) @ np.append(p_world, 1.0)
    if p[2] <= 0:
        return None
    u = K.fx * p[0] / p[2] + K.cx
    v = K.fy * p[1] / p[2] + K.cy
    if 2 <= u < K.width - 2 and 2 <= v < K.height - 2:
        return int(round(u)), int(round(v))
    return None


def hue(rgb: np.ndarray) -> float:
    return float(cv2.cvtColor(rgb.reshape(1, 1, 3).astype(np.uint8), cv2.COLOR_RGB2HSV)[0, 0, 0])


def test_brick_colours_and_white_patches_appear_where_the_poses_say(pile_view):
    scene, T, frame = pile_view
    checked = 0
    for b in scene.bricks:
        centre = b.pose @ np.array([0.0, 0.0, 0.1, 1.0])
        side = b.pose @ np.array([0.3 * b.type.length, 0.0, 0.1, 1.0])
        pc, ps = project(T, centre[:3]), project(T, side[:3])
        if pc is None or ps is None:
            continue
        patch = frame.rgb[pc[1], pc[0]].astype(int)
        body = frame.rgb[ps[1], ps[0]].astype(int)
        assert patch.min() > 190, f"{b.id}: patch pixel {patch} is not white"
        nominal = np.array(b.rgb, float)
        assert hue(body) == pytest.approx(hue(nominal), abs=8), f"{b.id}: body {body} vs {nominal}"
        assert frame.brick_index[ps[1], ps[0]] == scene.bricks.index(b)
        assert frame.patch[pc[1], pc[0]] and not frame.patch[ps[1], ps[0]]
        checked += 1
    assert checked >= 8


def test_depth_equals_ray_casting_through_pixel_centres(pile_view):
    o3d = pytest.importorskip("open3d")
    from services.sim.meshes import scene_mesh

    scene, T, frame = pile_view
    mesh = scene_mesh(scene)
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(mesh.triangles))
    vs, us = np.mgrid[0 : K.height : 7, 0 : K.width : 7]
    d_cam = np.stack([(us - K.cx) / K.fx, (vs - K.cy) / K.fy, np.ones_like(us, float)], -1)
    d_cam = d_cam.reshape(-1, 3)
    d_world = d_cam @ T[:3, :3].T
    rays = np.hstack([np.broadcast_to(T[:3, 3], d_world.shape), d_world]).astype(np.float32)
    t = rc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()  # along the unnormalised ray = z
    z = frame.true_depth[vs.ravel(), us.ravel()]
    both = np.isfinite(t) & (z > 0)
    assert both.mean() > 0.99
    agree = np.abs(t[both] - z[both]) < 1e-3
    assert agree.mean() > 0.995  # the rest are pixel centres exactly on a face edge


def test_depth_is_noisy_like_a_d435_and_has_holes(pile_view):
    scene, T, frame = pile_view
    valid = frame.depth > 0
    assert 0.005 < 1.0 - valid.mean() < 0.3
    err = (frame.depth - frame.true_depth)[valid]
    sigma_expected = 0.001 + 0.0025 * np.median(frame.true_depth[valid]) ** 2
    assert np.std(err) == pytest.approx(sigma_expected, rel=0.3)
    # Holes gather at depth edges (brick outlines), not in the middle of faces.
    edge = cv2.morphologyEx(frame.true_depth, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0.05
    assert (~valid[edge]).mean() > 5 * (~valid[~edge]).mean()


def test_the_l_marker_is_magenta_with_yellow_squares_where_its_pose_says():
    scene = scenes.ugv_wall_scene(3, n_built=0)
    M = scene.ugv_marker_pose
    eye = (M @ np.array([1.6, 1.2, 2.0, 1.0]))[:3]
    T = look_at(eye, (M @ np.array([1.6, -0.2, 0.0, 1.0]))[:3])
    rgb, _ = render_rgbd(scene, T, K, seed=0)
    # Checker cells of 8 cm from the outer corner (-0.4, -0.4): cell (i, j) even = yellow.
    for i, j in [(6, 2), (7, 2), (10, 1), (11, 1), (20, 3), (21, 3)]:
        p = M @ np.array([-0.4 + (i + 0.5) * 0.08, -0.4 + (j + 0.5) * 0.08, 0.0, 1.0])
        uv = project(T, p[:3])
        assert uv is not None
        px = rgb[uv[1], uv[0]].astype(int)
        if (i + j) % 2 == 0:
            assert px[0] > 150 and px[1] > 140 and px[2] < 80, f"cell {i},{j} not yellow: {px}"
        else:
            assert px[0] > 120 and px[1] < 80 and px[2] > 90, f"cell {i},{j} not magenta: {px}"


def test_same_seed_same_frame_other_seed_other_noise(pile_view):
    scene, T, frame = pile_view
    again = render(scene, T, K, seed=1)
    other = render(scene, T, K, seed=2)
    assert np.array_equal(frame.rgb, again.rgb) and np.array_equal(frame.depth, again.depth)
    assert not np.array_equal(frame.rgb, other.rgb)
    assert np.array_equal(frame.true_depth, other.true_depth)


def test_overexposure_saturates_patches_and_brightens_everything(pile_view):
    scene, T, frame = pile_view
    bright = render(scene, T, K, seed=1, overexposure=0.8)
    assert (bright.rgb[frame.patch] == 255).all(axis=1).mean() > 0.95
    assert bright.rgb.mean() > frame.rgb.mean() + 40


def test_uav_wall_view_shows_the_wall_and_the_bricks_on_it():
    scene, T = scenes.uav_wall_view(1)
    frame = render(scene, T, K, seed=0)
    placed = [i for i, b in enumerate(scene.bricks) if b.status == "placed"]
    assert placed
    seen = set(np.unique(frame.brick_index)) & set(placed)
    assert seen, "no brick on the wall is visible"
    z = frame.true_depth[K.height // 2, K.width // 2]
    assert 3.0 < z < 8.0  # the camera looks at the wall from 4-6 m
    assert any(b.type in BrickType for b in scene.bricks)
