"""Swerve kinematics of the UGV's four steerable hub-motor wheels (pure: arrays in, arrays out).

Body frame: x forward, y left, z up; a twist is (vx, vy, omega) in m/s and rad/s. Each wheel
at (x_i, y_i) must roll with v_i = (vx - omega*y_i, vy + omega*x_i). A wheel that would have
to turn its steering by more than 90 degrees instead points the other way and rolls backwards,
so no servo ever turns more than a quarter turn for a new command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Lenz et al. 2020, Sec. "UGV": footprint 1.9 x 1.4 m, up to 4 m/s.
FOOTPRINT = (1.9, 1.4)
MAX_WHEEL_SPEED = 4.0


def _default_wheels() -> np.ndarray:
    # Wheel contact points, inset 0.15 m from the footprint's corners (not given in the paper).
    hx, hy = FOOTPRINT[0] / 2 - 0.15, FOOTPRINT[1] / 2 - 0.15
    return np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]])  # FL, FR, RL, RR


@dataclass(frozen=True)
class SwerveGeometry:
    wheels: np.ndarray = field(default_factory=_default_wheels)  # (4, 2) metres, body frame
    max_wheel_speed: float = MAX_WHEEL_SPEED  # m/s
    steer_limit: float = math.pi  # |angle| the steering servo can reach, rad

    def __post_init__(self) -> None:
        w = np.asarray(self.wheels, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) < 2:
            raise ValueError(f"wheels must be an (n>=2, 2) array, got shape {w.shape}")
        object.__setattr__(self, "wheels", w)


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def wheel_velocities(geom: SwerveGeometry, twist: np.ndarray) -> np.ndarray:
    """(n, 2) wheel ground velocities for a body twist (vx, vy, omega)."""
    vx, vy, w = np.asarray(twist, dtype=float)
    x, y = geom.wheels[:, 0], geom.wheels[:, 1]
    return np.stack([vx - w * y, vy + w * x], axis=1)


@dataclass(frozen=True)
class WheelCommand:
    angles: np.ndarray  # rad, steering angle per wheel
    speeds: np.ndarray  # m/s, signed rolling speed per wheel
    scale: float  # the factor the twist was scaled by to respect the wheel speed limit


def inverse(
    geom: SwerveGeometry, twist: np.ndarray, current: np.ndarray, eps: float = 1e-6
) -> WheelCommand:
    """Steering angles and wheel speeds for `twist`, each angle the shortest turn from `current`.

    Wheels whose speed would be below `eps` keep their current angle (a stopped wheel has no
    direction). If any wheel would exceed the speed limit the whole twist is scaled down, which
    keeps the direction of travel and the centre of rotation.
    """
    current = np.asarray(current, dtype=float)
    v = wheel_velocities(geom, twist)
    speed = np.hypot(v[:, 0], v[:, 1])
    peak = float(speed.max())
    scale = 1.0 if peak <= geom.max_wheel_speed else geom.max_wheel_speed / peak
    speed = speed * scale
    angle = np.arctan2(v[:, 1], v[:, 0])
    # Every angle + k*pi points the wheel along the same line (odd k: rolling backwards). Take
    # the one inside the servo's range nearest the current angle; with a range of at least
    # +-90 deg one of them is always within a quarter turn.
    k = np.arange(-3, 4)
    cand = angle[:, None] + k[None, :] * math.pi
    turn = np.abs(cand - current[:, None])
    turn = np.where(np.abs(cand) <= geom.steer_limit + 1e-12, turn, np.inf)
    best = np.argmin(turn, axis=1)
    target = cand[np.arange(len(angle)), best]
    speed = np.where(k[best] % 2 == 1, -speed, speed)
    still = np.abs(speed) < eps
    target = np.where(still, current, target)
    speed = np.where(still, 0.0, speed)
    return WheelCommand(angles=target, speeds=speed, scale=scale)


def forward(geom: SwerveGeometry, angles: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Body twist that best explains the wheels' velocities (least squares; exact if consistent)."""
    angles = np.asarray(angles, dtype=float)
    speeds = np.asarray(speeds, dtype=float)
    x, y = geom.wheels[:, 0], geom.wheels[:, 1]
    n = len(x)
    a = np.zeros((2 * n, 3))
    a[0::2, 0] = 1.0
    a[0::2, 2] = -y
    a[1::2, 1] = 1.0
    a[1::2, 2] = x
    b = np.empty(2 * n)
    b[0::2] = speeds * np.cos(angles)
    b[1::2] = speeds * np.sin(angles)
    twist, *_ = np.linalg.lstsq(a, b, rcond=None)
    return twist


def cosine_scaled(command: WheelCommand, measured: np.ndarray) -> np.ndarray:
    """Wheel speeds scaled by cos(steering error): a wheel still turning pushes only its share."""
    err = np.asarray(command.angles) - np.asarray(measured, dtype=float)
    return command.speeds * np.clip(np.cos(err), 0.0, 1.0)


def integrate(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Pose (x, y, yaw) after moving with a constant body twist for dt (exact arc)."""
    x, y, th = pose
    vx, vy, w = twist
    if abs(w) < 1e-9:
        dx, dy = vx * dt, vy * dt
    else:
        s, c = math.sin(w * dt), math.cos(w * dt)
        dx = (vx * s - vy * (1 - c)) / w
        dy = (vx * (1 - c) + vy * s) / w
    ct, st = math.cos(th), math.sin(th)
    return np.array([x + ct * dx - st * dy, y + st * dx + ct * dy, float(wrap(th + w * dt))])
