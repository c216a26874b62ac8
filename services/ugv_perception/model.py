"""The world-model guess the perception pipeline is asked to confirm, and small geometry helpers.

All poses are 4x4 float64 homogeneous transforms. The target frame (pile or wall) has Z up; brick
poses are relative to it, so the whole pile/wall moves when the target pose is corrected.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.vocab import BRICK_HEIGHT, BRICK_WIDTH, BrickType


@dataclass(frozen=True)
class BrickGuess:
    """One brick the world model believes is there: pose T_target_brick (brick centre, x long)."""

    id: str
    type: BrickType
    pose: np.ndarray

    @property
    def size(self) -> np.ndarray:
        return np.array([self.type.length, BRICK_WIDTH, BRICK_HEIGHT])


@dataclass(frozen=True)
class WorldGuess:
    """Target pose T_base_target and the bricks relative to it. `target` is "pile" or "wall"."""

    target: str
    pose: np.ndarray
    bricks: list[BrickGuess] = field(default_factory=list)

    def brick_poses(self, T_base_target: np.ndarray | None = None) -> np.ndarray:
        """(N,4,4) brick poses in the base frame for a given (default: guessed) target pose."""
        T = self.pose if T_base_target is None else T_base_target
        if not self.bricks:
            return np.zeros((0, 4, 4))
        return T[None] @ np.stack([b.pose for b in self.bricks])

    def sizes(self) -> np.ndarray:
        return np.array([b.size for b in self.bricks]).reshape(-1, 3)


@dataclass(frozen=True)
class Scan:
    """Measured points in the base frame and, per point, the sensor origin it was seen from."""

    points: np.ndarray  # (N,3)
    origins: np.ndarray  # (N,3)

    @staticmethod
    def from_sensor(points_sensor: np.ndarray, T_base_sensor: np.ndarray) -> Scan:
        p = points_sensor[:, :3].astype(np.float64) @ T_base_sensor[:3, :3].T + T_base_sensor[:3, 3]
        o = np.broadcast_to(T_base_sensor[:3, 3], p.shape).copy()
        return Scan(p, o)

    @staticmethod
    def concat(scans: list[Scan]) -> Scan:
        if not scans:
            return Scan(np.zeros((0, 3)), np.zeros((0, 3)))
        return Scan(
            np.concatenate([s.points for s in scans]), np.concatenate([s.origins for s in scans])
        )


def rot_z(yaw: float | np.ndarray) -> np.ndarray:
    """Rotation(s) about Z; a scalar gives (3,3), an array (N,3,3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(c), np.ones_like(c)
    R = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
    return R


def pose_xyyaw(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw)
    T[:3, 3] = (x, y, z)
    return T


def yaw_of(T: np.ndarray) -> np.ndarray | float:
    """Heading of the x axis projected on the ground plane."""
    return np.arctan2(T[..., 1, 0], T[..., 0, 0])


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def tilt_of(T: np.ndarray) -> np.ndarray | float:
    """Angle between the pose's z axis and world up (0 for a brick lying flat)."""
    return np.arccos(np.clip(T[..., 2, 2], -1.0, 1.0))


def points_in_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over points (poly is (M,2), not closed)."""
    x, y = xy[:, 0:1], xy[:, 1:2]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < xint), axis=1) % 2 == 1


def finite_rows(a: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(a), axis=1)
