"""UR10e kinematics: forward kinematics (standard DH), Jacobian and numeric inverse kinematics.

Poses are UR style: ``[x, y, z, rx, ry, rz]`` in the base frame, metres and a rotation vector
(axis * angle, radians), exactly what ``getActualTCPPose()`` returns. Pure numpy, no I/O.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

# UR10e standard DH parameters (Universal Robots, "DH parameters for calculations of kinematics").
DH_D: Final = np.array([0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655])
DH_A: Final = np.array([0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0])
DH_ALPHA: Final = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
JOINT_LIMIT: Final = 2 * np.pi  # every UR10e joint turns +-360 degrees
REACH: Final = 1.30  # m, the UR10e's rated reach (shoulder axis to flange)

Array = NDArray[np.float64]


class IKError(ValueError):
    """No joint solution reaches the pose (out of reach or numerically stuck)."""


def rotvec_to_matrix(rv: ArrayLike) -> Array:
    """Rodrigues: rotation vector -> 3x3 rotation matrix."""
    rv = np.asarray(rv, dtype=float)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-12:
        return np.eye(3)
    k = rv / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * (kx @ kx)


def matrix_to_rotvec(r: ArrayLike) -> Array:
    """3x3 rotation matrix -> rotation vector with angle in [0, pi]."""
    r = np.asarray(r, dtype=float)
    cos = np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)
    theta = float(np.arccos(cos))
    if theta < 1e-9:
        return np.zeros(3)
    if np.pi - theta < 1e-6:
        # Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
        m = (r + np.eye(3)) / 2
        axis = m[int(np.argmax(np.diag(m)))]
        axis = axis / np.linalg.norm(axis)
        return axis * theta
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return w / (2 * np.sin(theta)) * theta


def pose_to_matrix(pose: ArrayLike) -> Array:
    """UR pose [x, y, z, rx, ry, rz] -> 4x4 homogeneous transform."""
    p = np.asarray(pose, dtype=float)
    t = np.eye(4)
    t[:3, :3] = rotvec_to_matrix(p[3:6])
    t[:3, 3] = p[:3]
    return t


def matrix_to_pose(t: ArrayLike) -> Array:
    t = np.asarray(t, dtype=float)
    return np.concatenate([t[:3, 3], matrix_to_rotvec(t[:3, :3])])


def _dh(theta: float, d: float, a: float, alpha: float) -> Array:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _chain(q: ArrayLike, tcp: ArrayLike | None) -> list[Array]:
    """Frames 0..6 (base, after each joint) and, last, the TCP frame."""
    q = np.asarray(q, dtype=float)
    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ _dh(q[i], DH_D[i], DH_A[i], DH_ALPHA[i]))
    frames.append(frames[-1] @ pose_to_matrix(tcp) if tcp is not None else frames[-1])
    return frames


def forward(q: ArrayLike, tcp: ArrayLike | None = None) -> Array:
    """TCP pose for joint angles q (flange pose when tcp is None)."""
    return matrix_to_pose(_chain(q, tcp)[-1])


def forward_matrix(q: ArrayLike, tcp: ArrayLike | None = None) -> Array:
    return _chain(q, tcp)[-1]


def jacobian(q: ArrayLike, tcp: ArrayLike | None = None) -> Array:
    """Geometric Jacobian (6x6): rows vx, vy, vz, wx, wy, wz in the base frame."""
    return _jacobian(_chain(q, tcp))


def _jacobian(frames: list[Array]) -> Array:
    p_end = frames[-1][:3, 3]
    j = np.zeros((6, 6))
    for i in range(6):
        z = frames[i][:3, 2]
        p = frames[i][:3, 3]
        j[:3, i] = np.cross(z, p_end - p)
        j[3:, i] = z
    return j


def pose_error(current: Array, target: Array) -> Array:
    """6-vector (position error, rotation-vector error) from 4x4 current to 4x4 target."""
    dp = target[:3, 3] - current[:3, 3]
    dr = matrix_to_rotvec(target[:3, :3] @ current[:3, :3].T)
    return np.concatenate([dp, dr])


def inverse(
    pose: ArrayLike,
    q_seed: ArrayLike,
    tcp: ArrayLike | None = None,
    tol_pos: float = 1e-6,
    tol_rot: float = 1e-6,
    max_iter: int = 100,
) -> Array:
    """Joint angles near q_seed that put the TCP at pose (damped least squares).

    Raises IKError when the pose is beyond reach or the iteration does not converge.
    """
    target = pose_to_matrix(pose)
    if np.linalg.norm(target[:3, 3] - np.array([0.0, 0.0, DH_D[0]])) > REACH + 0.35:
        raise IKError(f"pose {np.round(pose, 3).tolist()} is beyond the UR10e's reach")
    q = np.asarray(q_seed, dtype=float).copy()
    damping = 1e-3
    for _ in range(max_iter):
        frames = _chain(q, tcp)
        err = pose_error(frames[-1], target)
        if np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot:
            return _wrap_to_seed(q, np.asarray(q_seed, dtype=float))
        j = _jacobian(frames)
        step = j.T @ np.linalg.solve(j @ j.T + damping**2 * np.eye(6), err)
        # Bound the step so the linearisation stays valid far from the solution.
        norm = np.linalg.norm(step)
        if norm > 0.5:
            step *= 0.5 / norm
        q += step
    raise IKError(f"no joint solution for pose {np.round(pose, 4).tolist()} near the seed")


def _wrap_to_seed(q: Array, seed: Array) -> Array:
    """Shift each joint by whole turns to the value nearest the seed, within the joint limits
    (a value past a limit takes the turn the other way: clipping it would move the TCP)."""
    out = seed + (q - seed + np.pi) % (2 * np.pi) - np.pi
    out = np.where(out > JOINT_LIMIT, out - 2 * np.pi, out)
    return np.where(out < -JOINT_LIMIT, out + 2 * np.pi, out)


def within_limits(q: ArrayLike) -> bool:
    return bool(np.all(np.abs(np.asarray(q, dtype=float)) <= JOINT_LIMIT + 1e-9))
