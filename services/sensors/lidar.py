"""The LiDAR service: VLP-16 UDP packets -> `bw/<robot>/lidar/points` (foxglove.PointCloud).

Each full revolution becomes one cloud with fields x, y, z, intensity (float32), ring (uint16)
and time (float32, s since the revolution's first point), stamped with the node clock's time
of the first point. Presence says `streaming` or `no-data`, with the dropped-packet count in
the log.
"""

from __future__ import annotations

import msgspec
import numpy as np

from drivers.vlp16.driver import Vlp16Error, Vlp16Receiver
from runtime import ConfigError, Node, Service
from runtime.foxglove import PointCloud
from runtime.messages import Time

CLOUD_DTYPE = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("intensity", "<f4"),
        ("ring", "<u2"),
        ("time", "<f4"),
    ]
)


class LidarConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    host: str = "127.0.0.1"  # address to bind; on the robot the host's address on the LiDAR subnet
    port: int = 2368
    sensor_host: str = ""  # accept packets only from this address ("" = any)
    frame_id: str = "velodyne"
    topic: str = "lidar/points"
    silence_s: float = 1.0  # no revolution for this long -> presence says no-data


def to_cloud(points: np.ndarray, stamp: float, frame_id: str) -> PointCloud:
    out = np.empty(len(points), CLOUD_DTYPE)
    for name in CLOUD_DTYPE.names:
        out[name] = points[name]
    return PointCloud.from_array(out, Time.from_seconds(stamp), frame_id)


class LidarService(Service):
    name = "lidar"
    Config = LidarConfig

    def __init__(self, node: Node, config: LidarConfig) -> None:
        super().__init__(node, config)
        if config.host in ("", "0.0.0.0"):
            raise ConfigError(f"services.lidar.host: give the address to bind, got {config.host!r}")
        self.rx = Vlp16Receiver(
            config.host, config.port, clock=node.clock.now, sensor_host=config.sensor_host or None
        )
        self.status = ""

    async def setup(self) -> None:
        await self.rx.open()
        self.pub = self.node.publisher(self.node.key(self.config.topic), PointCloud)

    def _presence(self, status: str) -> None:
        if status != self.status:
            self.status = status
            self.node.declare_presence(self.name, status)
            self.log.info(f"lidar {self.config.host}:{self.config.port}: {status}")

    async def run(self) -> None:
        reported = 0
        while True:
            try:
                rev = await self.rx.next(timeout=self.config.silence_s)
            except Vlp16Error as e:
                self._presence("no-data")
                self.log.debug(str(e))
                continue
            self._presence("streaming")
            self.pub.put(to_cloud(rev.points, rev.stamp, self.config.frame_id))
            dropped = self.rx.stats.dropped_total
            if dropped > reported:
                reported = dropped
                self.log.warning(
                    f"lidar: {dropped} malformed packets dropped so far: {dict(self.rx.stats.dropped)}"
                )

    async def shutdown(self) -> None:
        self.rx.close()
