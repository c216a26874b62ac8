"""The gripper's ArUco marker: pose, low-pass filter, and the mask that hides the gripper."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from services.uav_perception.gripper_marker import (
    GripperMarkerDetector,
    GripperPoseFilter,
    MarkerParams,
    gripper_mask,
)
from services.uav_perception.pipeline import BrickPipeline, PipelineParams
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(60)


def _marker_view(synth, T_cam_marker: np.ndarray, img: np.ndarray, params: MarkerParams):
    """Paint the marker (with its white quiet zone) into img at T_cam_marker."""
    side = 200
    tag = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(params.dictionary), params.marker_id, side
    )
    quiet = np.full((side * 2, side * 2), 255, np.uint8)
    quiet[side // 2 : side // 2 + side, side // 2 : side // 2 + side] = tag
    h = params.marker_length  # the quiet zone doubles the edge
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)
    uv, _ = cv2.projectPoints(
        obj, cv2.Rodrigues(T_cam_marker[:3, :3])[0], T_cam_marker[:3, 3], synth.CAM.matrix(), None
    )
    src = np.array([[0, 0], [2 * side, 0], [2 * side, 2 * side], [0, 2 * side]], np.float32)
    H = cv2.getPerspectiveTransform(src, uv.reshape(4, 2).astype(np.float32))
    warped = cv2.warpPerspective(quiet, H, (img.shape[1], img.shape[0]), borderValue=0)
    inside = cv2.warpPerspective(np.ones_like(quiet), H, (img.shape[1], img.shape[0])) > 0
    img[inside] = np.repeat(warped[inside][:, None], 3, axis=1)
    return img


def _T(x: float, y: float, z: float, tilt: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.array([np.pi + tilt, 0.0, 0.0]))[0]  # facing the camera
    T[:3, 3] = (x, y, z)
    return T


def test_marker_pose_is_recovered_from_the_image(synth) -> None:
    params = MarkerParams()
    T_true = _T(0.05, 0.1, 0.7, tilt=0.2)
    img = _marker_view(synth, T_true, synth.render([], synth.down_camera(0, 0, 3.0)), params)
    obs = GripperMarkerDetector(params).detect(img, synth.CAM)
    assert obs is not None
    assert np.linalg.norm(obs.T_cam_marker[:3, 3] - T_true[:3, 3]) < 0.02
    R_err = cv2.Rodrigues(obs.T_cam_marker[:3, :3].T @ T_true[:3, :3])[0]
    assert np.linalg.norm(R_err) < np.deg2rad(5)


def test_no_marker_in_view_gives_no_observation(synth) -> None:
    img = synth.render([], synth.down_camera(0, 0, 3.0))
    assert GripperMarkerDetector().detect(img, synth.CAM) is None


def test_filter_smooths_jitter_and_forgets_after_misses() -> None:
    f = GripperPoseFilter(alpha=0.3, max_misses=2)
    rng = np.random.default_rng(0)
    est = []
    for _ in range(30):
        T = _T(0.0, 0.2, 0.7)
        T[:3, 3] += rng.normal(0, 0.01, 3)
        est.append(f.update(T)[:3, 3].copy())
    spread_in = 0.01
    assert np.std(np.array(est[10:])[:, 0]) < 0.6 * spread_in
    assert f.update(None) is not None  # survives a miss or two
    f.update(None)
    assert f.update(None) is None


def test_mask_covers_the_projected_gripper(synth) -> None:
    T = _T(0.0, 0.2, 0.7)
    mask = gripper_mask(T, synth.CAM)
    u, v = (synth.CAM.matrix() @ T[:3, 3])[:2] / T[2, 3]
    assert mask[int(v), int(u)] == 255
    assert mask[5, 5] == 0
    assert 0.05 < (mask > 0).mean() < 0.6


def test_a_brick_under_the_gripper_is_masked_and_others_are_still_found(synth) -> None:
    T_world_cam = synth.down_camera(0, 0, 3.0)
    hidden = synth.SynthBrick(BrickType.RED, 0.55, 0.0, 0.3)  # beside the marker, under the plate
    free = synth.SynthBrick(BrickType.GREEN, 1.6, 0.4, 0.0)
    img = synth.render([hidden, free], T_world_cam)
    T_cam_marker = _T(0.0, 0.1, 0.9)
    img = _marker_view(synth, T_cam_marker, img, MarkerParams())
    res = BrickPipeline(synth.CAM, PipelineParams()).process(img)
    assert res.T_cam_gripper is not None
    assert [d.type for d in res.detections] == [BrickType.GREEN]
    without = BrickPipeline(synth.CAM, PipelineParams(use_marker=False)).process(img)
    assert {d.type for d in without.detections} == {BrickType.RED, BrickType.GREEN}
