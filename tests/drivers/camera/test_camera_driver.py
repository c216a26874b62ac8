"""The OpenCV camera driver on real files: colour, 16-bit depth, end of stream, dead sources."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivers.camera.driver import AsyncCamera, Camera, CameraError

pytestmark = pytest.mark.timeout(30)


def colour_of(i: int) -> tuple[int, int, int]:
    return (20 * i % 256, 255 - 20 * i % 256, 128)  # as the `video` fixture writes them


def test_reads_colour_and_depth_frames_in_step(video: Path, depth_seq: str) -> None:
    cam = Camera(str(video), depth_source=depth_seq, name="down")
    cam.open()
    try:
        for i in range(5):
            f = cam.read()
            assert f.index == i + 1
            assert f.bgr.shape == (48, 64, 3)
            np.testing.assert_allclose(f.bgr.mean(axis=(0, 1)), colour_of(i), atol=4)
            assert f.depth is not None and f.depth.dtype == np.uint16
            assert int(f.depth[0, 0]) == 1000 + 100 * i
    finally:
        cam.close()


def test_end_of_a_file_is_a_camera_error_unless_looping(video: Path) -> None:
    cam = Camera(str(video), name="wrist")
    cam.open()
    for _ in range(5):
        cam.read()
    with pytest.raises(CameraError, match="camera wrist: .* stopped delivering frames"):
        cam.read()
    cam.close()
    looping = Camera(str(video), loop=True)
    looping.open()
    frames = [looping.read() for _ in range(7)]
    np.testing.assert_allclose(frames[5].bgr.mean(axis=(0, 1)), colour_of(0), atol=4)
    looping.close()


def test_a_missing_source_is_a_one_line_camera_error(tmp_path: Path) -> None:
    cam = Camera(str(tmp_path / "nope.avi"), name="left")
    with pytest.raises(CameraError, match="camera left: cannot open '.*nope.avi'"):
        cam.open()


def test_an_8_bit_depth_source_is_refused(video: Path, tmp_path: Path) -> None:
    d = tmp_path / "d8"
    d.mkdir()
    cv2.imwrite(str(d / "d_0000.png"), np.zeros((48, 64), np.uint8))
    cam = Camera(str(video), depth_source=str(d / "d_%04d.png"), name="right")
    cam.open()
    with pytest.raises(CameraError, match="expected single-channel 16-bit"):
        cam.read()
    cam.close()


async def release(fifo: Path) -> None:
    """Free the thread OpenCV left blocked opening the FIFO: give it writers until nobody
    waits on the FIFO any more (opening for writing then fails with ENXIO)."""
    idle = 0
    for _ in range(200):
        try:
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            idle = 0
        except OSError:
            idle += 1
            if idle >= 10:
                return
        await asyncio.sleep(0.02)
    raise AssertionError("OpenCV is still blocked on the FIFO")


def test_a_source_that_blocks_times_out_and_the_camera_reopens_later(
    tmp_path: Path, video: Path
) -> None:
    fifo = tmp_path / "stuck.mjpg"
    os.mkfifo(fifo)

    async def main() -> None:
        cam = AsyncCamera(Camera(str(fifo), name="down"), timeout=0.5)
        try:
            with pytest.raises(CameraError, match="camera down: opening took over 0.5 s"):
                await cam.open()
        finally:
            await release(fifo)
        cam.camera.source = str(video)
        await cam.open()
        assert (await cam.read()).index == 1
        await cam.close()

    asyncio.run(main())


def test_reads_a_stream_from_a_url(video: Path) -> None:
    """FFmpeg behind VideoCapture fetches the clip over HTTP from a loopback server."""
    import functools
    import http.server
    import threading

    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(video.parent))
    handler.log_message = lambda *a: None  # type: ignore[method-assign]
    server = http.server.ThreadingHTTPServer(("127.0.0.36", 25036), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        cam = Camera(f"http://127.0.0.36:25036/{video.name}", name="url")
        cam.open()
        frame = cam.read()
        np.testing.assert_allclose(frame.bgr.mean(axis=(0, 1)), colour_of(0), atol=4)
        cam.close()
    finally:
        server.shutdown()
        server.server_close()
