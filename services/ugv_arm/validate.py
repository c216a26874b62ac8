"""Request checks for the arm: limits and reachability, before anything moves. Pure."""

from __future__ import annotations

import math

import numpy as np

from drivers.ur import kinematics as kin
from drivers.ur.errors import Unreachable

LINE_SAMPLES = 20  # IK checks along a moveL path
POSE_TOLERANCE = 1e-4  # m: a joint solution must put the TCP this close to the pose


def finite_vector(values: list[float], n: int, what: str) -> np.ndarray:
    if len(values) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what}: every value must be finite, got {values}")
    return np.asarray(values, dtype=float)


def in_range(value: float, lo: float, hi: float, what: str, unit: str) -> None:
    if not (math.isfinite(value) and lo < value <= hi):
        raise ValueError(f"{what} {value:g} {unit} outside ({lo:g}, {hi:g}]")


def check_joints(q: list[float]) -> np.ndarray:
    qa = finite_vector(q, 6, "move_j: q")
    if not kin.within_limits(qa):
        bad = [i for i, v in enumerate(qa) if abs(v) > kin.JOINT_LIMIT]
        raise Unreachable(f"move_j: joint(s) {bad} outside +-{kin.JOINT_LIMIT:.4f} rad")
    return qa


def check_line(
    q_now: list[float],
    pose: list[float],
    tcp: list[float] | None,
    reach: float,
    min_z: float,
) -> np.ndarray:
    """Joint solution at the end of a straight line from the current pose; Unreachable if any
    point of the line is outside the workspace or has no IK solution near the previous one."""
    target = finite_vector(pose, 6, "move_l: pose")
    _workspace(target, reach, min_z, "move_l")
    start = kin.forward_matrix(q_now, tcp)
    goal = kin.pose_to_matrix(target)
    drot = kin.matrix_to_rotvec(goal[:3, :3] @ start[:3, :3].T)
    q = np.asarray(q_now, dtype=float)
    for f in np.linspace(0, 1, LINE_SAMPLES + 1)[1:]:
        m = np.eye(4)
        m[:3, 3] = start[:3, 3] + f * (goal[:3, 3] - start[:3, 3])
        m[:3, :3] = kin.rotvec_to_matrix(drot * f) @ start[:3, :3]
        try:
            q = kin.inverse(kin.matrix_to_pose(m), q, tcp)
        except kin.IKError:
            where = np.round(m[:3, 3], 3).tolist()
            raise Unreachable(f"move_l: no joint solution on the line at {where}") from None
    return q


def _workspace(target: np.ndarray, reach: float, min_z: float, what: str) -> None:
    shoulder = np.array([0.0, 0.0, kin.DH_D[0]])
    dist = float(np.linalg.norm(target[:3] - shoulder))
    if dist > reach:
        raise Unreachable(f"{what}: pose is {dist:.3f} m from the shoulder, reach is {reach:.3f} m")
    if target[2] < min_z:
        raise Unreachable(f"{what}: z {target[2]:.3f} m is below the floor limit {min_z:.3f} m")


def _reshape(q: np.ndarray, q0: np.ndarray) -> float:
    """How much a joint target changes the arm's shape: shoulder, elbow, wrists 1 and 2."""
    return float(np.max(np.abs(q[1:5] - q0[1:5])))


def joints_for_pose(
    q_now: list[float],
    pose: list[float],
    tcp: list[float] | None,
    reach: float,
    min_z: float,
) -> np.ndarray:
    """Joint target of a joint-space move to a TCP pose, from two IK seeds: the current joints,
    and the current joints with the base turned by the target's change of azimuth about the
    base axis. Of the solutions, the one that keeps the arm's shape wins (shoulder, elbow and
    the first two wrist joints move least; the base and the last wrist turn freely): from a
    seed near the current joints the numeric IK may swing the arm over its head to reach a
    pose behind it, a path that sweeps through whatever is above the robot. Unreachable if
    neither seed has a solution within the joint limits."""
    target = finite_vector(pose, 6, "move_j: pose")
    _workspace(target, reach, min_z, "move_j")
    q0 = np.asarray(q_now, dtype=float)
    here = kin.forward(q0, tcp)
    turn = math.atan2(target[1], target[0]) - math.atan2(here[1], here[0])
    turn = (turn + math.pi) % (2 * math.pi) - math.pi
    turned = q0.copy()
    turned[0] += turn
    best: np.ndarray | None = None
    for seed in (q0, turned):
        try:
            q = kin.inverse(target, seed, tcp)
        except kin.IKError:
            continue
        # the solution is wrapped and clipped to the joint limits: it must still reach the pose
        if np.max(np.abs(kin.forward(q, tcp)[:3] - target[:3])) > POSE_TOLERANCE:
            continue
        if best is None or _reshape(q, q0) < _reshape(best, q0):
            best = q
    if best is None:
        where = np.round(target[:3], 3).tolist()
        raise Unreachable(f"move_j: no joint solution for the pose at {where}")
    return best
