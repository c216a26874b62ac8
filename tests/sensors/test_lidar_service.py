"""The LiDAR service publishes one foxglove.PointCloud per revolution received over UDP."""

from __future__ import annotations

import asyncio
import socket

import numpy as np
import pytest
import vlp16_synth as synth

from runtime import Node, Policy
from runtime.foxglove import NumericType, PointCloud
from runtime.testing import node_pair, running
from services.sensors.lidar import LidarConfig, LidarService

pytestmark = pytest.mark.timeout(40)


async def shows(node: Node, entry: str, timeout: float = 5.0) -> list[str]:
    """Presence as seen from `node`, once it lists `entry` (tokens take a moment to travel)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while True:
        alive = await node.alive(timeout=0.5)
        if entry in alive or loop.time() > end:
            return alive
        await asyncio.sleep(0.05)


HOST = "127.0.0.34"


def test_revolutions_arrive_as_point_clouds_with_the_six_fields() -> None:
    async def main() -> None:
        raw = synth.revolution_packets(3.2)
        async with node_pair(host=HOST) as (a, b):
            cfg = LidarConfig(host=HOST, port=2368)
            async with running(LidarService, cfg, a) as svc:
                sub = b.subscribe(
                    "bw/ugv/lidar/points", PointCloud, maxsize=4, policy=Policy.DROP_OLDEST
                )
                tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

                async def stream() -> None:
                    # Like the sensor: packets keep coming, ~1.3 ms apart (batched here).
                    while True:
                        for i, pkt in enumerate(raw):
                            tx.sendto(pkt, (HOST, 2368))
                            if i % 19 == 0:
                                await asyncio.sleep(0.02)
                        tx.sendto(b"\x00" * 100, (HOST, 2368))

                sender = asyncio.create_task(stream())
                cloud = await sub.recv(timeout=5)
                assert [(f.name, f.type) for f in cloud.fields] == [
                    ("x", NumericType.FLOAT32),
                    ("y", NumericType.FLOAT32),
                    ("z", NumericType.FLOAT32),
                    ("intensity", NumericType.FLOAT32),
                    ("ring", NumericType.UINT16),
                    ("time", NumericType.FLOAT32),
                ]
                assert cloud.frame_id == "velodyne"
                pts = cloud.to_array()
                np.testing.assert_allclose(pts["x"], synth.WALL_X, atol=0.02)
                assert set(pts["ring"].tolist()) == set(range(16))
                assert 0.0 == pts["time"].min() and pts["time"].max() < 0.1
                assert cloud.timestamp.sec > 0
                second = await sub.recv(timeout=5)
                assert second.timestamp.to_seconds() > cloud.timestamp.to_seconds()
                alive = await shows(b, "ugv/lidar/streaming")
                for _ in range(50):
                    if svc.rx.stats.dropped["wrong size"]:
                        break
                    await asyncio.sleep(0.05)
                sender.cancel()
                tx.close()
                assert svc.rx.stats.dropped["wrong size"] >= 1
                assert "ugv/lidar/streaming" in alive

    asyncio.run(main())
