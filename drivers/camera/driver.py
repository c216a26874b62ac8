"""A camera on OpenCV VideoCapture: a device (index or /dev/videoN), a file, or a URL.

Colour comes from `source`. Depth comes from `depth_source` where there is one: a second
capture whose frames are single-channel 16-bit (a RealSense D435 depth node on V4L2 gives
Z16 in millimetres; a recording is a 16-bit PNG sequence such as `depth_%04d.png`). Colour
and depth are read in the same step, so a frame's two images belong together.

VideoCapture calls block (a USB camera that dies can block `read()` for good), so `AsyncCamera`
runs them on a thread of its own with a timeout, and a camera that times out is abandoned with
its thread and opened afresh on the next attempt.
"""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TypeVar

import cv2
import numpy as np

from runtime.errors import DeviceError

T = TypeVar("T")


class CameraError(DeviceError):
    """A camera could not be opened, or stopped delivering frames."""


@dataclass(frozen=True)
class Frame:
    bgr: np.ndarray  # (h, w, 3) uint8
    depth: np.ndarray | None  # (h, w) uint16 millimetres, or None
    index: int


_SEQUENCE = re.compile(r"%0?\d*d")

# OpenCV prints a WARN line to stderr for every failed open; the driver reports each failure
# itself, once, as a CameraError. (Process-wide; errors still get through.)
cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)


def _open_capture(source: str) -> cv2.VideoCapture:
    # One backend per kind of source: letting OpenCV probe every backend in turn makes a
    # source that blocks (a dead stream) block once per backend.
    if source.isdigit():
        return cv2.VideoCapture(int(source), cv2.CAP_V4L2)
    if source.startswith("/dev/video"):
        return cv2.VideoCapture(source, cv2.CAP_V4L2)
    if _SEQUENCE.search(source):
        return cv2.VideoCapture(source, cv2.CAP_IMAGES)
    return cv2.VideoCapture(source, cv2.CAP_FFMPEG)


def _is_file(source: str) -> bool:
    return not source.isdigit() and "://" not in source and not source.startswith("/dev/")


class Camera:
    """Blocking camera; use from one thread."""

    def __init__(
        self,
        source: str,
        depth_source: str | None = None,
        name: str = "camera",
        width: int = 0,
        height: int = 0,
        fps: float = 0.0,
        loop: bool = False,
    ) -> None:
        self.source = source
        self.depth_source = depth_source
        self.name = name
        self.width, self.height, self.fps = width, height, fps
        self.loop = loop  # rewind a file at its end (playback and simulation)
        self._cap: cv2.VideoCapture | None = None
        self._depth: cv2.VideoCapture | None = None
        self._index = 0

    def open(self) -> None:
        self.close()
        cap = _open_capture(self.source)
        if not cap.isOpened():
            raise CameraError(f"camera {self.name}: cannot open {self.source!r}")
        if self.width and self.height:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        if self.fps:
            cap.set(cv2.CAP_PROP_FPS, self.fps)
        self._cap = cap
        if self.depth_source:
            dcap = _open_capture(self.depth_source)
            if not dcap.isOpened():
                self.close()
                raise CameraError(f"camera {self.name}: cannot open depth {self.depth_source!r}")
            # Keep the 16-bit samples as they are instead of converting them to 8-bit BGR.
            dcap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
            self._depth = dcap
        self._index = 0

    def close(self) -> None:
        for cap in (self._cap, self._depth):
            if cap is not None:
                cap.release()
        self._cap = self._depth = None

    @property
    def is_open(self) -> bool:
        return self._cap is not None

    def _rewind(self) -> bool:
        if not (self.loop and _is_file(self.source)):
            return False
        for cap in (self._cap, self._depth):
            if cap is not None:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        return True

    def read(self) -> Frame:
        if self._cap is None:
            raise CameraError(f"camera {self.name}: not open")
        ok, bgr = self._cap.read()
        if not ok and self._rewind():
            ok, bgr = self._cap.read()
        if not ok or bgr is None:
            raise CameraError(f"camera {self.name}: {self.source!r} stopped delivering frames")
        if bgr.ndim == 2:
            bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR)
        depth = None
        if self._depth is not None:
            ok, depth = self._depth.read()
            if not ok or depth is None:
                raise CameraError(
                    f"camera {self.name}: depth {self.depth_source!r} stopped delivering frames"
                )
            if depth.dtype != np.uint16 or depth.ndim != 2:
                raise CameraError(
                    f"camera {self.name}: depth {self.depth_source!r} gives {depth.dtype} "
                    f"{depth.shape} frames, expected single-channel 16-bit millimetres"
                )
        self._index += 1
        return Frame(bgr=bgr, depth=depth, index=self._index)


class AsyncCamera:
    """The camera on its own thread; every call has a timeout."""

    def __init__(self, camera: Camera, timeout: float = 2.0) -> None:
        self.camera = camera
        self.timeout = timeout
        self._pool: ThreadPoolExecutor | None = None

    async def _run(self, fn: Callable[[], T], what: str) -> T:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(
                max_workers=1, thread_name_prefix=f"cam:{self.camera.name}"
            )
        fut = asyncio.get_running_loop().run_in_executor(self._pool, fn)
        try:
            return await asyncio.wait_for(fut, self.timeout)
        except TimeoutError:
            # The thread is stuck inside OpenCV: leave it behind, start afresh next time.
            self._pool.shutdown(wait=False)
            self._pool = None
            raise CameraError(
                f"camera {self.camera.name}: {what} took over {self.timeout:g} s"
            ) from None

    async def open(self) -> None:
        await self._run(self.camera.open, "opening")

    async def read(self) -> Frame:
        return await self._run(self.camera.read, "reading a frame")

    async def close(self) -> None:
        pool = self._pool
        self._pool = None
        if pool is not None:
            fut = asyncio.get_running_loop().run_in_executor(pool, self.camera.close)
            try:
                await asyncio.wait_for(fut, self.timeout)
            except TimeoutError:
                pass
            pool.shutdown(wait=False)
