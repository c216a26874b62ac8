"""The UGV perception service: keeps the latest LiDAR sweep and camera projections, answers
`perception/rpc/detect_pile`, `perception/rpc/detect_marker`, `perception/rpc/align` and
`perception/rpc/capture`.

Clouds come from `lidar/points` (foxglove.PointCloud, x y z intensity ring time, in the
sensor frame; the message's pose is the sensor pose in the arena frame, or the identity when
the pose comes on `lidar/pose`: then the cloud is paired with the pose at its stamp and kept
only if the scanner stood still, see `sweep.py`). A sweep is the machine moving the arm from
stop to stop, a `capture` at each, then `align` with `since` = the sweep's start. Images come
from the wrist camera with its pose on a FrameTransform topic. The work runs in a thread;
every failure becomes a "not found" answer with the reason, never an exception back to the
caller.
"""

from __future__ import annotations

import asyncio
import collections
import time

import cv2
import msgspec
import numpy as np

from runtime import Node, Policy, Service
from runtime.foxglove import CompressedImage, FrameTransform, PointCloud
from services.ugv_perception.marker import MarkerAccumulator, detect_in_image, estimate_marker
from services.ugv_perception.messages import (
    Align,
    AlignResult,
    BrickEstimate,
    Capture,
    CaptureResult,
    DetectMarker,
    DetectPile,
    MarkerResult,
    PileResult,
)
from services.ugv_perception.model import BrickGuess, Scan, WorldGuess, pose_xyyaw, yaw_of
from services.ugv_perception.pile import PileParams, detect_pile
from services.ugv_perception.pipeline import PipelineParams, perceive
from services.ugv_perception.sweep import PoseHistory, StillParams
from services.vocab import BrickType


class PerceptionConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    cloud_stream: str = "lidar/points"
    image_stream: str = "camera/image"  # the camera service's CompressedImage
    camera_pose_stream: str = "camera/pose"  # FrameTransform arena -> camera (OpenCV axes)
    # the scanner's pose in the arena, for clouds published with an identity pose
    sensor_pose_stream: str = "lidar/pose"
    sweep_seconds: float = 10.0  # clouds older than this are dropped
    max_clouds: int = 120
    still_window: float = 0.3  # s the scanner must have stood still before a cloud's stamp
    intrinsics: list[float] = msgspec.field(default_factory=lambda: [910.0, 910.0, 640.0, 360.0])
    geofence: list[list[float]] = []  # search area polygon (x, y); empty = everywhere
    # intrinsics: fx fy cx cy of the wrist camera; pile_size: along / across the long axis
    pile_size: list[float] = msgspec.field(default_factory=lambda: [5.8, 4.0])
    image_every: float = 0.5  # s between processed images


def _xyzyaw(T: np.ndarray) -> list[float]:
    return [float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), float(yaw_of(T))]


def _pose4(v: list[float], what: str) -> np.ndarray:
    if len(v) != 4 or not all(np.isfinite(v)):
        raise ValueError(f"{what} must be 4 finite numbers [x, y, z, yaw], got {v!r}")
    return pose_xyyaw(*v)


def _quat_to_R(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    )  # fmt: skip


def _pose_of(position, orientation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _quat_to_R(orientation)
    T[:3, 3] = (position.x, position.y, position.z)
    return T


def cloud_pose(msg: PointCloud) -> np.ndarray | None:
    """The sensor pose a cloud carries, or None if it is the identity (the pose stream says)."""
    T = _pose_of(msg.pose.position, msg.pose.orientation)
    return None if np.allclose(T, np.eye(4)) else T


def cloud_to_scan(msg: PointCloud, T_sensor: np.ndarray | None = None) -> Scan:
    """A PointCloud in the sensor frame as a Scan in the arena frame: the message's pose is the
    sensor pose, unless it is the identity and `T_sensor` (from the pose stream) is known."""
    a = msg.to_array()
    pts = np.stack([a["x"], a["y"], a["z"]], 1).astype(np.float64)
    T = cloud_pose(msg)
    if T is None:
        T = T_sensor if T_sensor is not None else np.eye(4)
    return Scan.from_sensor(pts, T)


def align_request_to_guess(req: Align) -> WorldGuess:
    bricks = []
    for b in req.bricks:
        try:
            t = BrickType(b.type.upper())
        except ValueError:
            raise ValueError(f"brick {b.id}: unknown type {b.type!r} (R/G/B/O)") from None
        bricks.append(BrickGuess(b.id, t, _pose4(b.pose, f"brick {b.id} pose")))
    return WorldGuess(req.target, _pose4(req.pose, "target pose"), bricks)


def run_align(req: Align, scan: Scan) -> AlignResult:
    """The pure part of the align RPC (testable without Zenoh)."""
    try:
        guess = align_request_to_guess(req)
        line = np.array([*req.line_dir[:2], 0.0]) if len(req.line_dir) >= 2 else None
        active = np.array([b.id not in set(req.exclude) for b in guess.bricks], bool)
        params = PipelineParams(prealign=req.target == "pile", refine_bricks=req.refine_bricks)
        res = perceive(scan, guess, line_dir=line, active=active, params=params)
    except Exception as exc:  # noqa: BLE001 - the caller gets a reason, never a traceback
        return AlignResult(found=False, reason=f"{type(exc).__name__}: {exc}")
    if not res.found:
        return AlignResult(found=False, reason=res.reason)
    return AlignResult(
        found=True,
        reason="ok",
        pose=_xyzyaw(res.target_pose),
        bricks=[
            BrickEstimate(
                id=b.id,
                type=b.type,
                pose=_xyzyaw(b.pose),
                world=_xyzyaw(b.pose_base),
                confidence=round(b.confidence, 4),
            )
            for b in res.bricks
        ],  # fmt: skip
    )


class PerceptionService(Service):
    name = "perception"
    Config = PerceptionConfig

    def __init__(self, node: Node, config: PerceptionConfig) -> None:
        self.node, self.cfg = node, config
        self._clouds: collections.deque[tuple[float, Scan]] = collections.deque(
            maxlen=config.max_clouds
        )
        self._marker = MarkerAccumulator(config.sweep_seconds)
        self._cam_pose: np.ndarray | None = None
        self._sensor_poses = PoseHistory(span=max(2.0, 4 * config.still_window))
        self._still = StillParams(window=config.still_window)
        self._moving = 0  # clouds dropped because the scanner moved
        self._last_image = -np.inf

    async def setup(self) -> None:
        n = self.node
        self._cloud_sub = n.subscribe(n.key(self.cfg.cloud_stream), PointCloud, maxsize=4)
        self._img_sub = n.subscribe(
            n.key(self.cfg.image_stream), CompressedImage, maxsize=1, policy=Policy.KEEP_LATEST
        )
        self._pose_sub = n.subscribe(
            n.key(self.cfg.camera_pose_stream), FrameTransform, maxsize=1,
            policy=Policy.KEEP_LATEST,
        )  # fmt: skip
        self._sensor_sub = n.subscribe(
            n.key(self.cfg.sensor_pose_stream), FrameTransform, maxsize=1,
            policy=Policy.KEEP_LATEST,
        )  # fmt: skip
        n.serve(n.key("perception/rpc/detect_pile"), DetectPile, self.detect_pile)
        n.serve(n.key("perception/rpc/detect_marker"), DetectMarker, self.detect_marker)
        n.serve(n.key("perception/rpc/align"), Align, self.align)
        n.serve(n.key("perception/rpc/capture"), Capture, self.capture)

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._clouds_loop())
            tg.create_task(self._images_loop())
            tg.create_task(self._pose_loop())
            tg.create_task(self._sensor_pose_loop())

    async def _clouds_loop(self) -> None:
        async for msg in self._cloud_sub:
            try:
                self._add_cloud(msg)
            except (ValueError, KeyError) as exc:
                self.node.log.warning(f"perception: dropped a bad cloud: {exc}")

    def _add_cloud(self, msg: PointCloud) -> None:
        """Keep a cloud with its sensor pose: its own, or the pose stream's at its stamp if the
        scanner stood still then (a cloud taken in motion is counted and dropped)."""
        stamp = msg.timestamp.to_seconds()
        if stamp <= 0.0:
            stamp = self.node.clock.now()
        T = cloud_pose(msg)
        if T is None and len(self._sensor_poses):
            T = self._sensor_poses.still_at(stamp, self._still)
            if T is None:
                self._moving += 1
                return
        # the accumulation window and `since` go by arrival (a replayed or synthetic stream's
        # stamps need not be on this clock); a cloud in flight when a sweep stop began was
        # taken standing still, or the check above dropped it
        self._clouds.append((self.node.clock.now(), cloud_to_scan(msg, T)))

    def _since(self, t0: float) -> int:
        return sum(1 for t, _ in self._clouds if t >= t0)

    async def _pose_loop(self) -> None:
        async for tf in self._pose_sub:
            self._cam_pose = _pose_of(tf.translation, tf.rotation)

    async def _sensor_pose_loop(self) -> None:
        async for tf in self._sensor_sub:
            t = tf.timestamp.to_seconds() or self.node.clock.now()
            self._sensor_poses.add(t, _pose_of(tf.translation, tf.rotation))

    async def _images_loop(self) -> None:
        fx, fy, cx, cy = self.cfg.intrinsics
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        async for img in self._img_sub:
            now = self.node.clock.now()
            if self._cam_pose is None or now - self._last_image < self.cfg.image_every:
                continue
            self._last_image = now
            bgr = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                self.node.log.warning(f"perception: dropped an undecodable {img.format} image")
                continue
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            det = await asyncio.to_thread(detect_in_image, rgb, K, self._cam_pose)
            if det.found:
                self._marker.add(now, det.ground_points)

    def scan(self, since: float = 0.0) -> Scan:
        """The clouds received from `since` on, or (0) those of the last `sweep_seconds`."""
        start = since if since > 0.0 else self.node.clock.now() - self.cfg.sweep_seconds
        return Scan.concat([s for t, s in self._clouds if t >= start])

    async def capture(self, req: Capture) -> CaptureResult:
        if not 0 < req.revolutions <= self.cfg.max_clouds or not req.timeout > 0:
            raise ValueError(
                f"capture: revolutions must be 1..{self.cfg.max_clouds} and timeout > 0, "
                f"got {req.revolutions}, {req.timeout}"
            )
        clock = self.node.clock
        t0, moving0 = clock.now(), self._moving
        while self._since(t0) < req.revolutions and clock.now() - t0 < req.timeout:
            await clock.sleep(0.02)
        new = [s for t, s in self._clouds if t >= t0]
        moving = self._moving - moving0
        found = len(new) >= req.revolutions
        reason = "ok" if found else (
            f"{len(new)} of {req.revolutions} clouds in {req.timeout:g} s"
            + (f" ({moving} dropped: the scanner moved)" if moving else "")
        )  # fmt: skip
        return CaptureResult(found=found, reason=reason, clouds=len(new),
                             points=sum(len(s.points) for s in new), moving=moving)  # fmt: skip

    async def detect_pile(self, req: DetectPile) -> PileResult:
        scan = self.scan(req.since)
        if len(scan.points) == 0:
            return PileResult(found=False, reason="no LiDAR cloud received yet")
        fence = np.array(self.cfg.geofence, float) if self.cfg.geofence else None
        g = req.guess if len(req.guess) == 3 and all(np.isfinite(req.guess)) else None
        params = PileParams(expected_size=tuple(self.cfg.pile_size))
        try:
            det = await asyncio.to_thread(
                detect_pile, scan.points, fence, params, g[2] if g else None,
                scan.origins[-1, :2], np.array(g[:2]) if g else None,
            )  # fmt: skip
        except Exception as exc:  # noqa: BLE001
            return PileResult(found=False, reason=f"{type(exc).__name__}: {exc}")
        if not det.found:
            return PileResult(found=False, reason=det.reason)
        c = min(det.clusters, key=lambda c: float(np.linalg.norm(c.centre - det.pose[:2, 3])))
        return PileResult(found=True, reason="ok", pose=_xyzyaw(det.pose),
                          extent=[float(v) for v in c.extent])  # fmt: skip

    async def detect_marker(self, req: DetectMarker) -> MarkerResult:
        try:
            res = await asyncio.to_thread(estimate_marker, self._marker.points())
        except Exception as exc:  # noqa: BLE001
            return MarkerResult(found=False, reason=f"{type(exc).__name__}: {exc}")
        if not res.found:
            return MarkerResult(found=False, reason=res.reason)
        return MarkerResult(found=True, reason="ok", pose=_xyzyaw(res.pose),
                            line_dir=[float(v) for v in res.line_dir[:2]])  # fmt: skip

    async def align(self, req: Align) -> AlignResult:
        scan = self.scan(req.since)
        if len(scan.points) == 0:
            return AlignResult(found=False, reason="no LiDAR cloud received yet")
        t0 = time.perf_counter()
        res = await asyncio.to_thread(run_align, req, scan)
        self.node.log.info(f"perception: align {req.target}: {res.reason} "
                           f"({time.perf_counter() - t0:.2f} s)")  # fmt: skip
        return res
