"""The tracker's output message: confirmed brick hypotheses with covariance and type."""

from __future__ import annotations

import msgspec

from runtime import Message
from runtime.messages import Time


class BrickTrackMsg(msgspec.Struct, kw_only=True):
    id: int
    type: str  # BrickType token
    position: list[float]  # world (ENU) x, y, z of the brick's centre
    yaw: float  # rad, modulo pi
    covariance: list[float]  # 16 values: 4x4 over (x, y, z, yaw), row-major
    hits: int
    sources: list[str]  # cameras that saw it


class BrickTracks(Message):
    __schema__ = "bw.uav.tracker.BrickTracks"
    timestamp: Time = msgspec.field(default_factory=Time)
    frame_id: str = "world"
    tracks: list[BrickTrackMsg] = msgspec.field(default_factory=list)
