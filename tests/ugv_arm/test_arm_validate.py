"""Request validation of the arm service: clear errors before anything moves."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.ur import kinematics as kin
from drivers.ur.errors import Unreachable
from services.ugv_arm import validate

pytestmark = pytest.mark.timeout(30)

Q = [0.0, -1.4, 1.5, -1.7, -1.57, 0.0]


def test_a_reachable_line_returns_the_joint_solution_at_its_end():
    pose = kin.forward(Q)
    pose[2] -= 0.2
    q = validate.check_line(Q, list(pose), None, 1.3, -0.4)
    assert np.allclose(kin.forward(q)[:3], pose[:3], atol=1e-6)


def test_beyond_reach_is_refused_with_the_distance():
    with pytest.raises(Unreachable, match=r"from the shoulder, reach is 1.300 m"):
        validate.check_line(Q, [1.6, 0.0, 0.3, 0.0, 3.14, 0.0], None, 1.3, -0.4)


def test_below_the_floor_is_refused():
    pose = kin.forward(Q)
    pose[2] = -0.6
    with pytest.raises(Unreachable, match="below the floor"):
        validate.check_line(Q, list(pose), None, 1.3, -0.4)


def test_a_line_through_the_base_singularity_region_is_refused():
    # From one side of the base to the other, straight through the base column.
    start = kin.forward(Q)
    goal = start.copy()
    goal[:2] = -start[:2]
    with pytest.raises(Unreachable, match="no joint solution on the line"):
        validate.check_line(Q, list(goal), None, 1.3, -0.4)


def test_bad_numbers_and_limits_name_the_field():
    with pytest.raises(ValueError, match="move_l: pose: expected 6 numbers, got 3"):
        validate.finite_vector([1, 2, 3], 6, "move_l: pose")
    with pytest.raises(ValueError, match="finite"):
        validate.finite_vector([0, 0, float("nan"), 0, 0, 0], 6, "move_l: pose")
    with pytest.raises(ValueError, match=r"move_l: speed 5 m/s outside \(0, 1\]"):
        validate.in_range(5.0, 0, 1.0, "move_l: speed", "m/s")
    with pytest.raises(Unreachable, match=r"joint\(s\) \[2\]"):
        validate.check_joints([0, 0, 7.0, 0, 0, 0])


def test_a_pose_behind_the_base_gets_the_joints_that_turn_the_base_and_keep_the_arm():
    start = kin.forward(Q)
    goal = start.copy()
    goal[:2] = -start[:2]  # the line there is refused (above); the joint move is not
    q = validate.joints_for_pose(Q, list(goal), None, 1.3, -0.4)
    assert np.allclose(kin.forward(q)[:3], goal[:3], atol=1e-6)
    assert abs(abs(q[0] - Q[0]) - np.pi) < 0.05  # the base turned half round...
    assert np.max(np.abs(np.subtract(q[1:4], Q[1:4]))) < 0.1  # ...the arm kept its shape


def test_a_joint_move_to_a_pose_checks_the_workspace_first():
    with pytest.raises(Unreachable, match=r"move_j: pose is .* reach is 1.300 m"):
        validate.joints_for_pose(Q, [1.6, 0.0, 0.3, 0.0, 3.14, 0.0], None, 1.3, -0.4)
    with pytest.raises(Unreachable, match="move_j: z .* below the floor"):
        validate.joints_for_pose(Q, [0.5, 0.0, -0.6, 0.0, 3.14, 0.0], None, 1.3, -0.4)


def test_ik_near_a_joint_limit_turns_the_other_way_instead_of_clipping():
    seed = np.array([0.0, -1.4, 1.5, -1.7, -1.57, 2 * np.pi - 0.1])
    pose = kin.forward(np.array([0.0, -1.4, 1.5, -1.7, -1.57, 0.3]))  # wrist 3 at 2 pi + 0.3
    q = kin.inverse(pose, seed)
    assert kin.within_limits(q)
    assert np.allclose(kin.forward(q)[:3], pose[:3], atol=1e-6)
