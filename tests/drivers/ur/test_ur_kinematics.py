"""UR10e kinematics: FK against hand-computed poses, IK round trips, Jacobian vs differences."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.ur import kinematics as kin

pytestmark = pytest.mark.timeout(30)


def test_zero_pose_is_the_arm_stretched_along_minus_x():
    # q = 0: upper arm and forearm along -x (a2, a3 < 0), wrist offsets d4 (y), d5 (-z), d6 (y).
    pose = kin.forward([0, 0, 0, 0, 0, 0])
    expected = [-0.6127 - 0.57155, -(0.17415 + 0.11655), 0.1807 - 0.11985]
    assert np.allclose(pose[:3], expected, atol=1e-9)


def test_shoulder_lift_of_minus_90_degrees_points_the_arm_up():
    pose = kin.forward([0, -np.pi / 2, 0, 0, 0, 0])
    assert pose[2] == pytest.approx(0.1807 + 0.6127 + 0.57155, abs=1e-6)


def test_tcp_offset_moves_the_pose_along_the_flange_z_axis():
    q = [0.3, -1.2, 1.1, -1.4, -1.5, 0.4]
    flange = kin.forward_matrix(q)
    tcp = kin.forward_matrix(q, [0, 0, 0.2, 0, 0, 0])
    assert np.allclose(tcp[:3, 3], flange[:3, 3] + 0.2 * flange[:3, 2], atol=1e-9)


def test_rotation_vector_round_trip_including_near_pi():
    rng = np.random.default_rng(1)
    for rv in [*rng.normal(size=(50, 3)), [np.pi - 1e-7, 0, 0], [0, 0, 0]]:
        rv = np.asarray(rv, dtype=float)
        back = kin.matrix_to_rotvec(kin.rotvec_to_matrix(rv))
        assert np.allclose(kin.rotvec_to_matrix(back), kin.rotvec_to_matrix(rv), atol=1e-6)


def test_jacobian_matches_finite_differences():
    q = np.array([0.2, -1.0, 1.2, -1.7, -1.4, 0.3])
    j = kin.jacobian(q)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        a, b = kin.forward_matrix(q + dq), kin.forward_matrix(q - dq)
        assert np.allclose((a[:3, 3] - b[:3, 3]) / (2 * eps), j[:3, i], atol=1e-5)


def test_inverse_kinematics_round_trip_from_a_nearby_seed():
    rng = np.random.default_rng(7)
    for _ in range(30):
        q = np.array([0.0, -1.3, 1.4, -1.6, -1.57, 0.0]) + rng.uniform(-0.6, 0.6, 6)
        pose = kin.forward(q)
        seed = q + rng.uniform(-0.1, 0.1, 6)
        sol = kin.inverse(pose, seed)
        assert np.allclose(kin.forward(sol)[:3], pose[:3], atol=1e-6)
        assert np.allclose(
            kin.forward_matrix(sol)[:3, :3], kin.forward_matrix(q)[:3, :3], atol=1e-6
        )


def test_inverse_kinematics_refuses_a_pose_beyond_reach():
    with pytest.raises(kin.IKError, match="beyond"):
        kin.inverse([3.0, 0, 0.5, 0, 3.14, 0], [0, -1.57, 1.57, -1.57, -1.57, 0])
