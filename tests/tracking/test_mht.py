"""The multi-hypothesis tracker: confirmation, gating by colour and distance, deletion."""

from __future__ import annotations

import numpy as np
import pytest

from services.tracking.mht import Measurement, MultiHypothesisTracker, TrackerParams, fold
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(30)

R, G = BrickType.RED, BrickType.GREEN


def _m(x: float, y: float, t: BrickType = R, yaw: float = 0.0, sigma: float = 0.03) -> Measurement:
    return Measurement(np.array([x, y, 0.1]), np.eye(3) * sigma**2, yaw, 0.003, t, "down")


def test_a_brick_seen_three_times_is_confirmed_once() -> None:
    trk = MultiHypothesisTracker()
    assert trk.update(0.0, [_m(1.0, 2.0)]) == []
    assert trk.update(0.1, [_m(1.01, 2.0)]) == []
    confirmed = trk.update(0.2, [_m(0.99, 2.01)])
    assert len(confirmed) == 1 and confirmed[0].type == R
    assert np.allclose(confirmed[0].position[:2], [1.0, 2.0], atol=0.02)


def test_fusing_noisy_detections_beats_each_one() -> None:
    rng = np.random.default_rng(1)
    trk = MultiHypothesisTracker()
    errs = []
    for k in range(30):
        z = np.array([3.0, -1.0]) + rng.normal(0, 0.05, 2)
        errs.append(np.linalg.norm(z - [3.0, -1.0]))
        trk.update(0.1 * k, [_m(*z, sigma=0.05)])
    (tr,) = trk.confirmed()
    assert np.linalg.norm(tr.position[:2] - [3.0, -1.0]) < 0.5 * np.mean(errs)
    assert tr.cov[0, 0] < 0.05**2 / 5


def test_different_colours_at_one_place_stay_apart_and_neighbours_too() -> None:
    trk = MultiHypothesisTracker()
    for k in range(4):
        trk.update(0.1 * k, [_m(0.0, 0.0, R), _m(0.02, 0.0, G), _m(0.5, 0.0, R)])
    kinds = sorted((t.type.value, round(float(t.position[0]), 1)) for t in trk.confirmed())
    assert kinds == [("G", 0.0), ("R", 0.0), ("R", 0.5)]


def test_far_detection_starts_a_new_hypothesis_instead_of_pulling_the_track() -> None:
    trk = MultiHypothesisTracker()
    for k in range(3):
        trk.update(0.1 * k, [_m(0.0, 0.0)])
    trk.update(0.3, [_m(1.0, 0.0)])
    xs = sorted(round(float(t.position[0]), 2) for t in trk.tracks)
    assert xs == [0.0, 1.0]


def test_yaw_near_plus_minus_ninety_degrees_is_one_orientation() -> None:
    trk = MultiHypothesisTracker()
    for k in range(6):
        trk.update(0.1 * k, [_m(0.0, 0.0, yaw=np.pi / 2 - 0.02 if k % 2 else -np.pi / 2 + 0.02)])
    (tr,) = trk.confirmed()
    assert abs(fold(tr.yaw - np.pi / 2)) < 0.03
    assert fold(np.pi) == pytest.approx(0.0, abs=1e-12)


def test_hypotheses_missed_while_in_view_are_deleted_and_unseen_ones_age_out() -> None:
    p = TrackerParams(max_misses=2, max_age=1.0)
    trk = MultiHypothesisTracker(p)
    for k in range(3):
        trk.update(0.1 * k, [_m(0.0, 0.0), _m(5.0, 0.0)])
    in_view = lambda pos: pos[0] < 2.5  # noqa: E731 - the camera now sees only x < 2.5
    for k in range(3, 6):
        trk.update(0.1 * k, [], in_view)
    assert [round(float(t.position[0])) for t in trk.tracks] == [5]
    trk.update(2.0, [], in_view)
    assert trk.tracks == []


def test_a_single_spurious_detection_never_becomes_a_track() -> None:
    trk = MultiHypothesisTracker()
    trk.update(0.0, [_m(7.0, 7.0)])
    for k in range(1, 20):
        trk.update(0.1 * k, [_m(0.0, 0.0)])
    assert [round(float(t.position[0])) for t in trk.confirmed()] == [0]
    assert all(np.linalg.norm(t.position[:2] - [7.0, 7.0]) > 1 for t in trk.tracks)


def test_detections_without_world_pose_or_malformed_are_skipped_not_fatal() -> None:
    from services.tracking.service import to_measurements
    from services.uav_perception.messages import BrickDetectionMsg, BrickDetections

    def det(**kw) -> BrickDetectionMsg:
        base = dict(
            type="R",
            corners_px=[0.0] * 8,
            T_cam_brick=[0.0] * 16,
            cov_cam=[0.0] * 9,
            yaw_sigma=0.05,
            reproj_px=0.1,
            in_world=True,
            position=[1.0, 2.0, 0.1],
            cov_world=[1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4],
        )
        base.update(kw)
        return BrickDetectionMsg(**base)

    msg = BrickDetections(
        camera="camera_down",
        detections=[
            det(),
            det(in_world=False),
            det(type="X"),
            det(position=[1.0, float("nan"), 0.0]),
            det(cov_world=[1.0]),
        ],
    )
    ms, skipped = to_measurements(msg)
    assert (len(ms), skipped) == (1, 4)
    assert ms[0].type == R and ms[0].source == "camera_down"
