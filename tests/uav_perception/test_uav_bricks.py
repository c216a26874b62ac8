"""Brick detection on synthetic down-camera images with exact ground truth."""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np
import pytest

from services.uav_perception.bricks import BrickParams, classify_colour, detect_bricks
from services.uav_perception.patches import PatchParams, kernel_size, segment_patches
from services.vocab import BrickType


def fold(angle: float) -> float:
    """An angle modulo pi (a brick is symmetric), in [-pi/2, pi/2)."""
    return float((angle + np.pi / 2) % np.pi - np.pi / 2)


pytestmark = pytest.mark.timeout(60)


def _detect(img: np.ndarray, cam) -> tuple[list, Counter]:
    seg = segment_patches(img)
    reasons: Counter[str] = Counter()
    found, _ = detect_bricks(img, seg.mask, seg.scale, cam, reasons=reasons)
    return found, reasons


def _world(det, T_world_cam):
    return T_world_cam @ det.T_cam_brick


@pytest.mark.parametrize("height", [2.0, 4.0, 6.0, 8.0])
def test_every_brick_in_view_is_found_with_its_colour_and_pose(height: float, synth) -> None:
    rng = np.random.default_rng(int(height))
    bricks = synth.brick_grid(rng)
    T = synth.down_camera(0.0, 0.0, height, rng.uniform(-np.pi, np.pi))
    found, _ = _detect(synth.render(bricks, T, seed=int(height)), synth.CAM)
    bricks = [b for b in bricks if synth.patch_in_view(b, T)]
    assert len(bricks) >= 2
    assert len(found) == len(bricks)
    for b in bricks:
        d = min(found, key=lambda d: np.linalg.norm(_world(d, T)[:2, 3] - [b.x, b.y]))
        Tw = _world(d, T)
        assert d.type == b.type
        assert np.linalg.norm(Tw[:2, 3] - [b.x, b.y]) < 0.03 * height
        yaw = np.arctan2(Tw[1, 0], Tw[0, 0])
        assert abs(fold(yaw - b.yaw)) < np.deg2rad(4.0)  # never the 90 degree mix-up


def test_patch_on_two_coloured_brick_is_rejected_for_disagreeing_colours(synth) -> None:
    T = synth.down_camera(0, 0, 3.0)
    img = synth.render([synth.SynthBrick(BrickType.RED, 0.0, 0.0, 0.0)], T)
    # Repaint the brick's right half blue: the corners no longer agree on one colour.
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    right = (hsv[:, :, 1] > 120) & (np.arange(img.shape[1])[None, :] > 640)
    img[right] = (30, 60, 200)
    found, reasons = _detect(img, synth.CAM)
    assert found == []
    assert reasons["colour_disagree"] == 1


def test_white_square_on_sand_is_not_a_brick(synth) -> None:
    T = synth.down_camera(0, 0, 3.0)
    img = synth.render([], T)
    cv2.rectangle(img, (600, 320), (660, 380), (245, 245, 245), -1)
    found, reasons = _detect(img, synth.CAM)
    assert found == []
    assert reasons["corner_not_saturated_outside"] == 1


def test_patch_cut_by_the_image_border_is_not_reported(synth) -> None:
    T = synth.down_camera(0, 0, 3.0)
    # The patch (2.8 m below the camera) centred on the image's top edge.
    b = synth.SynthBrick(BrickType.GREEN, 0.0, 2.8 * 360 / 910, 0.0)
    found, reasons = _detect(synth.render([b], T), synth.CAM)
    assert found == []
    assert reasons["at_border"] >= 1


def test_overexposed_sand_still_leaves_patches_detectable(synth) -> None:
    T = synth.down_camera(0, 0, 4.0, 0.4)
    bricks = synth.brick_grid(np.random.default_rng(3))
    img = synth.render(bricks, T).astype(np.float32)
    img = np.clip(img * 1.75 + 18, 0, 255).astype(np.uint8)  # sand clips to white
    found, _ = _detect(img, synth.CAM)
    assert {d.type for d in found} >= {BrickType.RED, BrickType.GREEN, BrickType.BLUE}
    assert len(found) >= 5


def test_colour_classes_follow_the_vocabulary_colours() -> None:
    params = BrickParams()
    for t in BrickType:
        hsv = cv2.cvtColor(np.array([[t.rgb]], np.uint8), cv2.COLOR_RGB2HSV)[0, 0]
        assert classify_colour(hsv, params) == t
    sand = cv2.cvtColor(np.array([[(196, 178, 140)]], np.uint8), cv2.COLOR_RGB2HSV)[0, 0]
    assert classify_colour(sand, params) is None


def test_box_kernel_is_290_px_at_full_width_and_scales_with_resolution() -> None:
    p = PatchParams()
    assert kernel_size(1280, p) == 145  # at half resolution
    assert kernel_size(640, p) == 73
    assert kernel_size(2560, p) == 291


def test_a_rectangular_patch_takes_its_longer_image_side_as_the_brick_axis(synth) -> None:
    params = BrickParams(patch_size=(0.24, 0.12))
    rng = np.random.default_rng(11)
    bricks = [synth.SynthBrick(BrickType.GREEN, 0.0, 0.0, rng.uniform(-np.pi, np.pi))]
    T = synth.down_camera(0.0, 0.0, 3.0, 0.7)
    img = synth.render(bricks, T, patch_size=params.patch_size)
    seg = segment_patches(img)
    found, _ = detect_bricks(img, seg.mask, seg.scale, synth.CAM, params)
    assert len(found) == 1
    Tw = T @ found[0].T_cam_brick
    assert abs(fold(np.arctan2(Tw[1, 0], Tw[0, 0]) - bricks[0].yaw)) < np.deg2rad(3.0)
    side01 = np.linalg.norm(found[0].corners[1] - found[0].corners[0])
    side12 = np.linalg.norm(found[0].corners[2] - found[0].corners[1])
    assert side01 > 1.5 * side12  # corner 0 -> 1 is the long side


def test_known_attitude_keeps_patches_level_and_rejects_tilted_ones(synth) -> None:
    rng = np.random.default_rng(4)
    bricks = synth.brick_grid(rng)
    T = synth.down_camera(0.0, 0.0, 7.0, 0.5)
    img = synth.render(bricks, T, seed=4)
    seg = segment_patches(img)
    up_cam = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    found, _ = detect_bricks(img, seg.mask, seg.scale, synth.CAM, up_cam=up_cam)
    assert len(found) == len(bricks)
    for d in found:
        assert d.T_cam_brick[:3, 2] @ up_cam > np.cos(np.deg2rad(15))  # 20 px patches at 7 m
    # A camera that believes it is rolled by 60 degrees sees no level patch.
    c, s = np.cos(np.deg2rad(60)), np.sin(np.deg2rad(60))
    wrong_up = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ up_cam
    reasons: Counter[str] = Counter()
    found, _ = detect_bricks(img, seg.mask, seg.scale, synth.CAM, reasons=reasons, up_cam=wrong_up)
    assert found == []
    assert reasons["patch_not_level"] == len(bricks)
