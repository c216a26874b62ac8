"""The fake arm's motion model: trapezoid timing, braking, contact switch, protective stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.ur import kinematics as kin
from drivers.ur.fake_arm import Box, FakeArm, Profile

pytestmark = pytest.mark.timeout(30)


def test_trapezoid_duration_is_distance_over_speed_plus_ramp():
    p = Profile(length=1.0, speed=0.5, accel=1.0, t0=0.0)
    assert p.duration() == pytest.approx(1.0 / 0.5 + 0.5 / 1.0)
    assert p.at(p.duration())[0] == pytest.approx(1.0)
    assert p.at(1.0)[1] == pytest.approx(0.5)


def test_short_move_uses_a_triangular_profile():
    p = Profile(length=0.01, speed=1.0, accel=1.0, t0=0.0)
    assert p.duration() == pytest.approx(2 * math.sqrt(0.01))
    s_mid, v_mid = p.at(p.duration() / 2)
    assert s_mid == pytest.approx(0.005) and v_mid == pytest.approx(math.sqrt(0.01))


def test_braking_profile_stops_after_v_squared_over_two_a():
    p = Profile(length=1.0, speed=0.0, accel=2.0, t0=1.0, s0=0.3, v0=0.4, braking=True)
    s_end, v_end = p.at(10.0)
    assert s_end == pytest.approx(0.3 + 0.4**2 / 4) and v_end == pytest.approx(0.0)


def test_move_l_ends_on_the_target_pose_on_a_straight_line():
    arm = FakeArm(time_scale=1000.0)
    start = kin.forward(arm.q)
    target = start.copy()
    target[:3] += [0.1, 0.05, -0.2]
    arm.move_l(list(target), 0.25, 1.2)
    m = arm.motion
    assert m is not None
    # Every IK sample of the path lies on the segment start -> target.
    d = target[:3] - start[:3]
    for q in m.path_q:
        p = kin.forward(q)[:3] - start[:3]
        assert np.linalg.norm(p - d * (p @ d) / (d @ d)) < 1e-6
    while arm.sample().moving:
        pass
    assert np.allclose(arm.sample().tcp_pose[:3], target[:3], atol=1e-6)


def test_contact_switch_closes_over_a_surface_and_pressing_on_protective_stops():
    arm = FakeArm(time_scale=1.0)
    pose = arm.sample().tcp_pose
    arm.set_surfaces([Box(-2, 2, -2, 2, pose[2] + 0.002)])
    assert arm.sample().digital_in & 1
    arm.set_surfaces([Box(-2, 2, -2, 2, pose[2] + 0.05)])
    arm.sample()
    assert arm.protective_stop


def test_unreachable_move_l_raises_and_leaves_the_arm_still():
    arm = FakeArm()
    q0 = arm.q.copy()
    with pytest.raises(kin.IKError):
        arm.move_l([2.5, 0.0, 0.3, 0.0, 3.14, 0.0], 0.25, 1.2)
    assert arm.motion is None and np.allclose(arm.q, q0)
