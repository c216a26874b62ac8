"""Small synthetic down-camera images drawn with OpenCV, with exact ground truth.

A brick is its top face (a coloured quadrilateral) with the white patch inside, drawn
with perspective from a pinhole camera; the ground is a grey-beige noise texture.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from services.uav_perception.camera import CameraModel
from services.vocab import BRICK_HEIGHT, BRICK_WIDTH, PATCH_RGB, PATCH_SIZE, BrickType

CAM = CameraModel(1280, 720, 910.0, 910.0, 640.0, 360.0)


@dataclass
class SynthBrick:
    type: BrickType
    x: float
    y: float
    yaw: float

    def pose(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = [self.x, self.y, BRICK_HEIGHT / 2]
        return T


def down_camera(x: float, y: float, height: float, yaw: float = 0.0) -> np.ndarray:
    """T_world_cam of a camera at (x, y, height) looking straight down."""
    c, s = np.cos(yaw), np.sin(yaw)
    R_world_cam = np.array([[c, s, 0], [s, -c, 0], [0, 0, -1]], float)
    T = np.eye(4)
    T[:3, :3] = R_world_cam
    T[:3, 3] = [x, y, height]
    return T


def _project(T_world_cam: np.ndarray, pts_world: np.ndarray, cam: CameraModel) -> np.ndarray:
    T_cam_world = np.linalg.inv(T_world_cam)
    p = (T_cam_world[:3, :3] @ pts_world.T).T + T_cam_world[:3, 3]
    uv = (cam.matrix() @ p.T).T
    return uv[:, :2] / uv[:, 2:3]


def _rect(T: np.ndarray, lx: float, ly: float, z: float) -> np.ndarray:
    a, b = lx / 2, ly / 2
    local = np.array([[a, b, z, 1], [-a, b, z, 1], [-a, -b, z, 1], [a, -b, z, 1]], float)
    return (T @ local.T).T[:, :3]


def render(
    bricks: list[SynthBrick],
    T_world_cam: np.ndarray,
    cam: CameraModel = CAM,
    seed: int = 0,
    noise: float = 4.0,
    patch_size: tuple[float, float] = PATCH_SIZE,
) -> np.ndarray:
    """RGB uint8 image of the bricks' top faces on textured ground."""
    rng = np.random.default_rng(seed)
    img = np.empty((cam.height, cam.width, 3), np.uint8)
    base = rng.normal(0, 12, (cam.height // 8, cam.width // 8)).astype(np.float32)
    base = cv2.resize(base, (cam.width, cam.height), interpolation=cv2.INTER_CUBIC)
    for ch, level in enumerate((170, 155, 130)):
        img[:, :, ch] = np.clip(level + base, 0, 255).astype(np.uint8)
    # Draw far bricks first so nearer ones cover them.
    cam_pos = T_world_cam[:3, 3]
    for b in sorted(bricks, key=lambda b: -np.hypot(b.x - cam_pos[0], b.y - cam_pos[1])):
        T = b.pose()
        top = _project(T_world_cam, _rect(T, b.type.length, BRICK_WIDTH, BRICK_HEIGHT / 2), cam)
        patch = _project(T_world_cam, _rect(T, *patch_size, BRICK_HEIGHT / 2), cam)
        cv2.fillConvexPoly(img, np.rint(top * 16).astype(np.int32), b.type.rgb, cv2.LINE_AA, 4)
        cv2.fillConvexPoly(img, np.rint(patch * 16).astype(np.int32), PATCH_RGB, cv2.LINE_AA, 4)
    if noise > 0:
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return img


def brick_grid(rng: np.random.Generator, n: int = 6) -> list[SynthBrick]:
    """Bricks 1.3 x 0.9 m apart with random yaw, cycling red, green, blue (blue bricks sit
    at the outer columns so their 1.2 m never overlaps a neighbour)."""
    types = [BrickType.BLUE, BrickType.RED, BrickType.GREEN]
    out = []
    for i in range(n):
        t = types[i % 3]
        out.append(
            SynthBrick(
                t,
                (i % 3 - 1) * 1.3 + rng.uniform(-0.1, 0.1),
                (i // 3 - 0.5) * 0.9 + rng.uniform(-0.1, 0.1),
                rng.uniform(-np.pi, np.pi),
            )
        )
    return out


@pytest.fixture
def synth():
    """This module: the synthetic renderer (tests import nothing from test folders)."""
    return sys.modules[__name__]


def patch_in_view(b: SynthBrick, T_world_cam: np.ndarray, cam: CameraModel = CAM) -> bool:
    """Whether the brick's whole patch projects inside the image (4 px margin)."""
    uv = _project(T_world_cam, _rect(b.pose(), *PATCH_SIZE, BRICK_HEIGHT / 2), cam)
    return bool(
        (uv[:, 0] > 4).all()
        and (uv[:, 0] < cam.width - 5).all()
        and (uv[:, 1] > 4).all()
        and (uv[:, 1] < cam.height - 5).all()
    )
