"""Drive-to-pose control (pure): pose error in, body twist out, limited in speed and acceleration.

Each axis approaches with the speed from which it can still stop within the remaining
distance (v = sqrt(2 a d), with 10 % margin on a so the braking never needs more than the
limit), capped by the speed limit and by what reaches the goal in one step; the command may change by at most `accel * dt` per step.
The goal counts as reached only once inside the tolerance AND slow enough to stop in one step,
so arriving never asks the wheels for more than the acceleration limit. Translation is computed in the world
frame and rotated into the body frame, so the robot drives a straight line while it turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.ugv_base.swerve import wrap


@dataclass(frozen=True)
class DriveLimits:
    max_speed: float = 1.0  # m/s (the base can do 4 m/s; near bricks and walls it should not)
    max_accel: float = 0.5  # m/s^2
    max_yaw_rate: float = 0.6  # rad/s
    max_yaw_accel: float = 0.6  # rad/s^2
    tol_xy: float = 0.01  # m
    tol_yaw: float = 0.01  # rad


@dataclass(frozen=True)
class DriveStep:
    twist: np.ndarray  # body frame (vx, vy, omega)
    distance: float  # m to the goal
    yaw_error: float  # rad to the goal
    arrived: bool


BRAKE_MARGIN = 0.9


def _approach(err: float, v_max: float, a_max: float, dt: float) -> float:
    # never more than covers the rest in one period: a coarse period would overshoot and
    # circle the goal (binds only within 2 a dt^2 of it: 0.4 mm at 50 Hz)
    return min(v_max, math.sqrt(2.0 * BRAKE_MARGIN * a_max * err), err / dt)


def _slew(prev: np.ndarray, want: np.ndarray, limit: float) -> np.ndarray:
    d = want - prev
    n = float(np.linalg.norm(d))
    return want if n <= limit else prev + d * (limit / n)


def step(
    pose: np.ndarray,
    goal: np.ndarray,
    previous_twist: np.ndarray,
    dt: float,
    limits: DriveLimits = DriveLimits(),
) -> DriveStep:
    """One control step from `pose` (x, y, yaw, world) toward `goal`, given the last command."""
    pose = np.asarray(pose, dtype=float)
    goal = np.asarray(goal, dtype=float)
    prev = np.asarray(previous_twist, dtype=float)
    delta = goal[:2] - pose[:2]
    dist = float(np.hypot(*delta))
    yaw_err = float(wrap(goal[2] - pose[2]))
    slow = (
        float(np.hypot(prev[0], prev[1])) <= limits.max_accel * dt
        and abs(prev[2]) <= limits.max_yaw_accel * dt
    )
    if dist < limits.tol_xy and abs(yaw_err) < limits.tol_yaw and slow:
        return DriveStep(np.zeros(3), dist, yaw_err, True)
    v_world = np.zeros(2)
    if dist > 1e-9:
        v_world = delta / dist * _approach(dist, limits.max_speed, limits.max_accel, dt)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    v_body = np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]])
    w = 0.0
    if abs(yaw_err) > 1e-9:
        w = math.copysign(
            _approach(abs(yaw_err), limits.max_yaw_rate, limits.max_yaw_accel, dt), yaw_err
        )
    lin = _slew(prev[:2], v_body, limits.max_accel * dt)
    ang = float(
        np.clip(w, prev[2] - limits.max_yaw_accel * dt, prev[2] + limits.max_yaw_accel * dt)
    )
    return DriveStep(np.array([lin[0], lin[1], ang]), dist, yaw_err, False)
