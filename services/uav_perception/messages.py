"""Messages of the UAV perception service (detections, wall) on Zenoh."""

from __future__ import annotations

import msgspec

from runtime import Message
from runtime.messages import Time


class BrickDetectionMsg(msgspec.Struct, kw_only=True):
    type: str  # BrickType token: R, G, B, O
    corners_px: list[float]  # 8 values: (u, v) of the 4 patch corners, 0 -> 1 along the brick
    T_cam_brick: list[float]  # 16 values, row-major
    cov_cam: list[float]  # 9 values: position covariance in the camera frame, m^2
    yaw_sigma: float
    reproj_px: float
    in_world: bool = False  # the UAV pose was known: the world fields are valid
    position: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    cov_world: list[float] = msgspec.field(default_factory=lambda: [0.0] * 9)
    yaw: float = 0.0  # world, about z, modulo pi


class BrickDetections(Message):
    __schema__ = "bw.uav.perception.BrickDetections"
    timestamp: Time = msgspec.field(default_factory=Time)
    camera: str = ""
    frame_id: str = ""
    detections: list[BrickDetectionMsg] = msgspec.field(default_factory=list)
    skipped: str = ""  # why the frame was not used ("" = it was)
    reasons: dict[str, int] = msgspec.field(default_factory=dict)  # dropped candidates


class WallSegmentMsg(msgspec.Struct, kw_only=True):
    start: list[float]  # world xy of the centreline
    end: list[float]
    model_index: int  # which of the W's four segments


class WallMsg(Message):
    __schema__ = "bw.uav.perception.Wall"
    timestamp: Time = msgspec.field(default_factory=Time)
    found: bool = False  # the pose below was updated from this observation
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    segments: list[WallSegmentMsg] = msgspec.field(default_factory=list)
    reasons: dict[str, int] = msgspec.field(default_factory=dict)
