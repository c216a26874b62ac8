"""The tracker service: world-frame brick detections in, confirmed tracks out.

Subscribes `perception/bricks` (every camera's BrickDetections) and publishes
`tracker/bricks` after each batch. Detections without a world pose (no UAV pose yet)
are counted and skipped.
"""

from __future__ import annotations

import msgspec
import numpy as np

from runtime import Policy, Service
from services.tracking.messages import BrickTrackMsg, BrickTracks
from services.tracking.mht import Measurement, MultiHypothesisTracker, TrackerParams
from services.uav_perception.messages import BrickDetections
from services.vocab import BrickType


class TrackerConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    detections_key: str = "perception/bricks"
    tracks_key: str = "tracker/bricks"
    frame_id: str = "world"
    gate: float = 16.0
    confirm_hits: int = 3
    max_age: float = 10.0


def to_measurements(msg: BrickDetections) -> tuple[list[Measurement], int]:
    """The usable world-frame detections of one message, and how many were not usable
    (no world pose yet, an unknown type token, malformed or non-finite numbers)."""
    out, skipped = [], 0
    types = {t.value: t for t in BrickType}
    for d in msg.detections:
        p = np.asarray(d.position, float)
        cov = np.asarray(d.cov_world, float)
        ok = d.in_world and d.type in types and p.shape == (3,) and cov.shape == (9,)
        if not ok or not (np.all(np.isfinite(p)) and np.all(np.isfinite(cov))):
            skipped += 1
            continue
        yaw_var = d.yaw_sigma**2 if np.isfinite(d.yaw_sigma) else 1.0
        yaw = d.yaw if np.isfinite(d.yaw) else 0.0
        out.append(Measurement(p, cov.reshape(3, 3), yaw, yaw_var, types[d.type], msg.camera))
    return out, skipped


class TrackerService(Service):
    name = "tracker"
    Config = TrackerConfig

    def __init__(self, node, config: TrackerConfig) -> None:  # noqa: ANN001
        super().__init__(node, config)
        self.tracker = MultiHypothesisTracker(
            TrackerParams(
                gate=config.gate, confirm_hits=config.confirm_hits, max_age=config.max_age
            )
        )
        self.unusable = 0  # detections without a world pose or malformed

    async def setup(self) -> None:
        n = self.node
        self.sub = n.subscribe(
            n.key(self.config.detections_key),
            BrickDetections,
            maxsize=32,
            policy=Policy.DROP_OLDEST,
        )
        self.pub = n.publisher(n.key(self.config.tracks_key), BrickTracks)

    async def run(self) -> None:
        async for msg in self.sub:
            self.pub.put(self.step(msg))

    def step(self, msg: BrickDetections) -> BrickTracks:
        ms, skipped = to_measurements(msg)
        if skipped:
            self.unusable += skipped
            self.log.debug(f"{skipped} detections from {msg.camera} unusable (no world pose?)")
        confirmed = self.tracker.update(msg.timestamp.to_seconds(), ms)
        return BrickTracks(
            timestamp=msg.timestamp,
            frame_id=self.config.frame_id,
            tracks=[
                BrickTrackMsg(
                    id=t.id,
                    type=t.type.value,
                    position=t.position.tolist(),
                    yaw=t.yaw,
                    covariance=t.cov.ravel().tolist(),
                    hits=t.hits,
                    sources=sorted(t.sources),
                )
                for t in confirmed
            ],
        )
