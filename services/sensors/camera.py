"""A camera service: OpenCV source -> `<node>/image` (foxglove.CompressedImage, JPEG) and,
where the source has depth, `<node>/depth` (foxglove.RawImage, 16UC1 millimetres).

One instance per camera, named by config (`wrist_camera` on the UGV; `camera_down`,
`camera_left`, `camera_right` on the UAV). A camera that does not open or stops delivering is
logged, shown in presence (`<name>/no-signal`, `<name>/streaming`) and retried every
`retry_s` until it comes back; the service itself keeps running.
"""

from __future__ import annotations

import asyncio

import cv2
import msgspec

from drivers.camera.driver import AsyncCamera, Camera, CameraError, Frame
from runtime import ConfigError, Node, Service
from runtime.foxglove import CompressedImage, RawImage
from runtime.messages import Time


class CameraConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str = "camera"  # service name, presence name and key node: bw/<robot>/<name>/image
    source: str = "0"  # device index, /dev/videoN, file, or URL
    depth_source: str = ""  # 16-bit depth capture ("" = none)
    frame_id: str = ""  # default: <name>_optical
    width: int = 0
    height: int = 0
    fps: float = 30.0  # publish at most this often
    jpeg_quality: int = 85
    loop: bool = False  # rewind files (playback, simulation)
    read_timeout: float = 2.0
    retry_s: float = 1.0


def encode(
    frame: Frame, stamp: float, frame_id: str, quality: int
) -> tuple[CompressedImage, RawImage | None]:
    ok, jpg = cv2.imencode(".jpg", frame.bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise CameraError(f"camera {frame_id}: JPEG encoding failed")
    t = Time.from_seconds(stamp)
    img = CompressedImage(timestamp=t, frame_id=frame_id, data=jpg.tobytes(), format="jpeg")
    depth = None
    if frame.depth is not None:
        h, w = frame.depth.shape
        depth = RawImage(
            timestamp=t,
            frame_id=frame_id,
            width=w,
            height=h,
            encoding="16UC1",
            step=2 * w,
            data=frame.depth.astype("<u2", copy=False).tobytes(),
        )
    return img, depth


class CameraService(Service):
    name = "camera"
    Config = CameraConfig

    def __init__(self, node: Node, config: CameraConfig) -> None:
        # Several cameras per process: each instance has its own name (presence, keys, log).
        self.name = config.name
        super().__init__(node, config)
        if not config.name or "/" in config.name:
            raise ConfigError(
                f"services.camera.name: one key chunk without '/', got {config.name!r}"
            )
        if not 1 <= config.jpeg_quality <= 100:
            raise ConfigError(
                f"services.{config.name}.jpeg_quality: expected 1..100, got {config.jpeg_quality}"
            )
        self.frame_id = config.frame_id or f"{config.name}_optical"
        self.cam = AsyncCamera(
            Camera(
                config.source,
                config.depth_source or None,
                name=config.name,
                width=config.width,
                height=config.height,
                fps=config.fps,
                loop=config.loop,
            ),
            timeout=config.read_timeout,
        )
        self.status = ""
        self.frames = 0
        self.failures = 0

    async def setup(self) -> None:
        # A camera that is not there yet is not a reason to fail: run() retries and reports it.
        self.img_pub = self.node.publisher(self.node.key(self.name, "image"), CompressedImage)
        self.depth_pub = self.node.publisher(self.node.key(self.name, "depth"), RawImage)

    def _presence(self, status: str, why: str = "") -> None:
        if status != self.status:
            self.status = status
            self.node.declare_presence(self.name, status)
            if why:
                self.log.warning(f"{why}; retrying every {self.config.retry_s:g} s")
            else:
                self.log.info(f"camera {self.name}: {status}")

    async def run(self) -> None:
        period = 1.0 / self.config.fps if self.config.fps > 0 else 0.0
        while True:
            try:
                await self.cam.open()
                while True:
                    frame = await self.cam.read()
                    stamp = self.node.clock.now()
                    img, depth = await asyncio.to_thread(
                        encode, frame, stamp, self.frame_id, self.config.jpeg_quality
                    )
                    self.img_pub.put(img)
                    if depth is not None:
                        self.depth_pub.put(depth)
                    self.frames += 1
                    self._presence("streaming")
                    if period:
                        await self.node.clock.sleep(period)
            except CameraError as e:
                self.failures += 1
                self._presence("no-signal", str(e))
                await self.cam.close()
                await self.node.clock.sleep(self.config.retry_s)

    async def shutdown(self) -> None:
        await self.cam.close()
