"""Pairing clouds with the scanner pose at their stamp: kept only when the scanner stood still."""

from __future__ import annotations

import numpy as np
import pytest

from services.ugv_perception.model import pose_xyyaw
from services.ugv_perception.sweep import PoseHistory, StillParams

pytestmark = pytest.mark.timeout(30)


def history(poses: list[tuple[float, float]]) -> PoseHistory:
    """(stamp, x) samples of a scanner moving along x."""
    h = PoseHistory(span=10.0)
    for t, x in poses:
        h.add(t, pose_xyyaw(x, 0.0, 1.0, 0.0))
    return h


def test_a_still_scanner_gives_its_pose_at_the_stamp():
    h = history([(0.05 * k, 0.5) for k in range(20)])
    T = h.still_at(0.9)
    assert T is not None and T[0, 3] == pytest.approx(0.5)


def test_a_cloud_taken_while_the_arm_moved_is_refused():
    h = history([(0.05 * k, 0.01 * k) for k in range(20)])  # 0.2 m/s
    assert h.still_at(0.9) is None


def test_stillness_is_asked_of_the_window_before_the_stamp_only():
    moving_then_still = [(0.05 * k, min(0.05 * k, 0.5)) for k in range(40)]  # stops at t = 0.5
    h = history(moving_then_still)
    P = StillParams(window=0.3)
    assert h.still_at(0.7, P) is None  # the window opens at 0.4, before the stop
    assert h.still_at(0.85, P) is not None
    turning = PoseHistory()
    for k in range(20):
        turning.add(0.05 * k, pose_xyyaw(0.5, 0.0, 1.0, np.deg2rad(2.0 * k)))
    assert turning.still_at(0.9, P) is None


def test_a_stamp_the_history_does_not_reach_back_to_is_not_trusted():
    h = history([(5.0 + 0.05 * k, 0.5) for k in range(10)])
    assert h.still_at(5.1) is None  # no sample from before its window
    assert h.still_at(5.4) is not None


def test_a_clock_that_jumps_back_starts_the_history_over():
    h = history([(10.0 + 0.05 * k, 0.5) for k in range(10)])
    h.add(1.0, pose_xyyaw(2.0, 0.0, 1.0, 0.0))
    assert len(h) == 1 and h.latest()[0, 3] == 2.0
