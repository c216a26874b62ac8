"""Bad frames give no detections and a named reason, never an exception."""

from __future__ import annotations

import numpy as np
import pytest

from services.uav_perception.camera import CameraModel
from services.uav_perception.pipeline import BrickPipeline, PipelineParams
from services.uav_perception.wall import localise_wall
from services.uav_perception.wall_lines import DepthView

pytestmark = pytest.mark.timeout(30)

P = PipelineParams(use_marker=False)


@pytest.mark.parametrize(
    ("frame", "reason"),
    [
        (np.zeros((720, 1280, 3), np.uint8), "black"),
        (np.full((720, 1280, 3), 255, np.uint8), "saturated"),
        (np.full((40, 60, 3), 128, np.uint8), "too_small"),
        (np.full((720, 1280), 128, np.uint8), "wrong_shape"),
        (np.full((720, 1280, 4), 128, np.uint8), "wrong_shape"),
        (np.full((720, 1280, 3), 0.5, np.float32), "wrong_dtype"),
        ("not an image", "not_an_image"),
        (np.full((360, 640, 3), 128, np.uint8), "calibration_size_mismatch"),
    ],
)
def test_unusable_frame_is_skipped_with_its_reason(synth, frame, reason: str) -> None:
    res = BrickPipeline(synth.CAM, P).process(frame)
    assert res.detections == []
    assert res.skipped == reason


def test_camera_without_calibration_detects_nothing(synth) -> None:
    img = synth.render([], synth.down_camera(0, 0, 3.0))
    res = BrickPipeline(None, P).process(img)
    assert (res.detections, res.skipped) == ([], "no_calibration")


def test_bad_calibration_is_named() -> None:
    cam = CameraModel(1280, 720, float("nan"), 910.0, 640.0, 360.0)
    res = BrickPipeline(cam, P).process(np.full((720, 1280, 3), 128, np.uint8))
    assert res.skipped == "bad_calibration"


def test_unaligned_depth_is_counted_and_pnp_poses_kept(synth) -> None:
    from services.vocab import BrickType

    T = synth.down_camera(0, 0, 3.0)
    img = synth.render([synth.SynthBrick(BrickType.RED, 0.0, 0.0, 0.0)], T)
    res = BrickPipeline(synth.CAM, P).process(img, np.zeros((10, 10), np.float32))
    assert len(res.detections) == 1
    assert res.reasons["depth_unaligned"] == 1


def test_depth_full_of_holes_keeps_the_pnp_pose(synth) -> None:
    from services.vocab import BrickType

    T = synth.down_camera(0, 0, 3.0)
    img = synth.render([synth.SynthBrick(BrickType.GREEN, 0.0, 0.0, 0.0)], T)
    res = BrickPipeline(synth.CAM, P).process(img, np.zeros((720, 1280), np.float32))
    assert len(res.detections) == 1
    assert res.reasons["depth_holes"] == 1


def test_wall_without_depth_or_ground_reports_why(synth) -> None:
    T = synth.down_camera(0, 0, 3.0)
    empty = DepthView(np.zeros((720, 1280), np.float32), synth.CAM, T)
    est = localise_wall([empty], (0.0, 0.0, 0.0), None)
    assert est.pose is None and est.reasons["no_ground"] == 1
    est = localise_wall([], (0.0, 0.0, 0.0), None)
    assert est.pose is None and est.reasons["no_depth"] == 1
    bad = DepthView(np.zeros((0,), np.float32), synth.CAM, T)
    est = localise_wall([bad], (0.0, 0.0, 0.0), None)
    assert est.pose is None and est.reasons["depth_missing"] == 1
