"""The camera service: images and depth over Zenoh; a missing camera is retried and shown in presence."""

from __future__ import annotations

import asyncio
from pathlib import Path

import cv2
import numpy as np
import pytest

from runtime import Node, Policy
from runtime.foxglove import CompressedImage, RawImage
from runtime.testing import node_pair, running
from services.sensors.camera import CameraConfig, CameraService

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


HOST = "127.0.0.35"


def write_clip(path: Path, colour=(40, 200, 90), n: int = 4) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for _ in range(n):
        w.write(np.full((48, 64, 3), colour, np.uint8))
    w.release()


def test_uav_down_camera_publishes_jpeg_and_16uc1_depth(tmp_path: Path) -> None:
    clip = tmp_path / "down.avi"
    write_clip(clip)
    (tmp_path / "depth").mkdir()
    for i in range(4):
        cv2.imwrite(
            str(tmp_path / "depth" / f"d_{i:04d}.png"), np.full((48, 64), 2500 + i, np.uint16)
        )

    async def main() -> None:
        cfg = CameraConfig(
            name="camera_down",
            source=str(clip),
            depth_source=str(tmp_path / "depth" / "d_%04d.png"),
            fps=20.0,
            loop=True,
        )
        async with node_pair(host=HOST, robot="uav") as (a, b):
            images = b.subscribe(
                "bw/uav/camera_down/image", CompressedImage, maxsize=2, policy=Policy.KEEP_LATEST
            )
            depths = b.subscribe(
                "bw/uav/camera_down/depth", RawImage, maxsize=2, policy=Policy.KEEP_LATEST
            )
            async with running(CameraService, cfg, a):
                img = await images.recv(timeout=5)
                assert img.format == "jpeg" and img.frame_id == "camera_down_optical"
                bgr = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR)
                np.testing.assert_allclose(bgr.mean(axis=(0, 1)), (40, 200, 90), atol=5)
                d = await depths.recv(timeout=5)
                assert (d.encoding, d.width, d.height, d.step) == ("16UC1", 64, 48, 128)
                mm = np.frombuffer(d.data, "<u2").reshape(48, 64)
                assert 2500 <= int(mm[0, 0]) <= 2503
                assert "uav/camera_down/streaming" in await shows(b, "uav/camera_down/streaming")

    asyncio.run(main())


def test_a_missing_camera_shows_no_signal_and_streams_once_it_appears(tmp_path: Path) -> None:
    clip = tmp_path / "wrist.avi"

    async def main() -> None:
        cfg = CameraConfig(name="wrist_camera", source=str(clip), retry_s=0.2, loop=True, fps=20.0)
        async with node_pair(host=HOST) as (a, b):
            images = b.subscribe(
                "bw/ugv/wrist_camera/image", CompressedImage, maxsize=1, policy=Policy.KEEP_LATEST
            )
            async with running(CameraService, cfg, a) as svc:
                await asyncio.sleep(0.5)
                assert "ugv/wrist_camera/no-signal" in await shows(b, "ugv/wrist_camera/no-signal")
                write_clip(clip)
                img = await images.recv(timeout=5)
                assert img.data[:2] == b"\xff\xd8"  # a JPEG
                assert "ugv/wrist_camera/streaming" in await shows(b, "ugv/wrist_camera/streaming")
                assert svc.failures >= 1

    asyncio.run(main())


def test_a_camera_that_stops_delivering_is_reported_and_retried(tmp_path: Path) -> None:
    clip = tmp_path / "short.avi"
    write_clip(clip, n=3)

    async def main() -> None:
        cfg = CameraConfig(
            name="camera_left", source=str(clip), retry_s=0.3, fps=50.0
        )  # no loop: ends
        async with node_pair(host=HOST, robot="uav") as (a, b):
            async with running(CameraService, cfg, a) as svc:
                for _ in range(40):
                    if svc.failures >= 2:
                        break
                    await asyncio.sleep(0.1)
                # Each retry re-opens the file, delivers its 3 frames, and reports the end again.
                assert svc.failures >= 2 and svc.frames >= 6

    asyncio.run(main())
