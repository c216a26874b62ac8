"""The world's sensors: where they are mounted, and their output as the real devices give it.

Cameras come out as the camera service publishes them (JPEG `foxglove.CompressedImage` on
`<robot>/<name>/image`, 16UC1 millimetre `foxglove.RawImage` on `<robot>/<name>/depth`), and
the wrist VLP-16 as UDP data packets to the LiDAR driver's port, so everything downstream runs
the same code on the robot and in simulation.
"""

from __future__ import annotations

import cv2
import msgspec
import numpy as np

from runtime.errors import ConfigError
from runtime.foxglove import CompressedImage, RawImage
from runtime.messages import Time
from services.sim.camera import Intrinsics
from services.sim.geometry import rot_x, rot_y, rot_z
from services.sim.state import WorldState


class CameraSimConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str = "camera_down"  # key node: bw/<robot>/<name>/image and /depth
    robot: str = "uav"
    attach: str = "base"  # base | tcp (the UGV's wrist)
    # T_attach_cam as x, y, z, roll, pitch, yaw (camera frame: x right, y down, z forward).
    mount: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, -0.1, np.pi, 0.0, 0.0])
    width: int = 1280
    height: int = 720
    fx: float = 910.0
    fy: float = 910.0
    cx: float = 640.0
    cy: float = 360.0
    period: float = 0.2  # s of sim time between frames
    depth: bool = True
    jpeg_quality: int = 85


class LidarSimConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    to: str = ""  # HOST:PORT of the LiDAR driver; "" = no LiDAR
    robot: str = "ugv"
    attach: str = "tcp"
    # T_attach_sensor: the wrist VLP-16 looking along the tool's z (down at what it picks).
    mount: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, -0.15, 0.0, 0.0, 0.0])
    period: float = 0.1
    noise_sigma: float = 0.03
    max_range: float = 100.0


def mount_matrix(values: list[float], where: str) -> np.ndarray:
    if len(values) != 6:
        raise ConfigError(f"{where}: expected [x, y, z, roll, pitch, yaw], got {values}")
    x, y, z, roll, pitch, yaw = values
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    T[:3, 3] = (x, y, z)
    return T


def check(cfg: CameraSimConfig | LidarSimConfig, where: str) -> np.ndarray:
    """Validate a sensor config; returns its mount."""
    if cfg.robot not in ("ugv", "uav"):
        raise ConfigError(f"{where}.robot: expected 'ugv' or 'uav', got {cfg.robot!r}")
    if cfg.attach not in ("base", "tcp"):
        raise ConfigError(f"{where}.attach: expected 'base' or 'tcp', got {cfg.attach!r}")
    if cfg.attach == "tcp" and cfg.robot != "ugv":
        raise ConfigError(f"{where}.attach: only the UGV has an arm TCP")
    if cfg.period <= 0:
        raise ConfigError(f"{where}.period: must be > 0, got {cfg.period}")
    return mount_matrix(cfg.mount, f"{where}.mount")


def sensor_pose(world: WorldState, robot: str, attach: str, mount: np.ndarray) -> np.ndarray:
    """T_world_sensor from the robot's pose (and its arm's TCP) and the mount."""
    if attach == "tcp":
        return world.tcp_world("ugv_gripper") @ mount
    return world.robots[robot] @ mount


def intrinsics(cfg: CameraSimConfig) -> Intrinsics:
    return Intrinsics(cfg.width, cfg.height, cfg.fx, cfg.fy, cfg.cx, cfg.cy)


def camera_messages(
    rgb: np.ndarray, depth: np.ndarray | None, stamp: float, frame_id: str, quality: int
) -> tuple[CompressedImage, RawImage | None]:
    """The camera service's message pair: JPEG colour, 16UC1 depth in millimetres (0 = hole)."""
    ok, jpg = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"camera {frame_id}: JPEG encoding failed")
    t = Time.from_seconds(stamp)
    img = CompressedImage(timestamp=t, frame_id=frame_id, data=jpg.tobytes(), format="jpeg")
    if depth is None:
        return img, None
    mm = np.clip(np.rint(depth * 1000.0), 0, 65535).astype("<u2")
    h, w = mm.shape
    raw = RawImage(
        timestamp=t,
        frame_id=frame_id,
        width=w,
        height=h,
        encoding="16UC1",
        step=2 * w,
        data=mm.tobytes(),
    )
    return img, raw
