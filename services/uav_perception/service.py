"""The UAV perception service: three cameras in, brick detections and the wall out.

Subscribes `<cam>/image` (foxglove.CompressedImage, or RawImage with `image_schema =
"raw"`) and `<cam>/depth` (foxglove.RawImage, 16UC1 mm or 32FC1 m) of each camera, and
the UAV pose (`uav_flight/tf`, foxglove.FrameTransform arena -> body). Publishes one
`perception/bricks` message per camera frame and `perception/wall` at `wall_hz`.
A frame that cannot be used (undecodable, black, no calibration, ...) is published with
no detections and `skipped` set, counted, and logged at most every `log_every_s`.
"""

from __future__ import annotations

import asyncio
from collections import Counter, deque

import msgspec
import numpy as np

from runtime import ConfigError, Policy, Service
from runtime.foxglove import CompressedImage, FrameTransform, RawImage
from runtime.messages import Time
from services.uav_perception.camera import CameraModel
from services.uav_perception.images import decode_depth, decode_rgb
from services.uav_perception.messages import (
    BrickDetectionMsg,
    BrickDetections,
    WallMsg,
    WallSegmentMsg,
)
from services.uav_perception.pipeline import BrickPipeline, PipelineParams, to_world
from services.uav_perception.wall import localise_wall
from services.uav_perception.wall_lines import DepthView

POSE_HISTORY = 256  # body poses kept to find the one a frame was taken at (~12 s at 20 Hz)

# Camera mounts on the body (FLU): down looks down (image up = forward), the side
# cameras look left and right with the image's down along the body's down.
_MOUNTS = {
    "camera_down": [0, -1, 0, 0, -1, 0, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1],
    "camera_left": [1, 0, 0, 0, 0, 0, 1, 0.1, 0, -1, 0, 0, 0, 0, 0, 1],
    "camera_right": [-1, 0, 0, 0, 0, 0, -1, -0.1, 0, -1, 0, 0, 0, 0, 0, 1],
}


class CameraEntry(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str  # key node of its topics: <ns>/<robot>/<name>/image and /depth
    width: int = 1280
    height: int = 720
    fx: float = 910.0  # 0 = not calibrated: its frames are skipped
    fy: float = 910.0
    cx: float = 640.0
    cy: float = 360.0
    dist: list[float] = msgspec.field(default_factory=list)
    mount: list[float] = msgspec.field(default_factory=list)  # 16 values T_body_cam; [] = default


def _default_cameras() -> list[CameraEntry]:
    return [CameraEntry(name=n) for n in ("camera_down", "camera_left", "camera_right")]


class UavPerceptionConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    cameras: list[CameraEntry] = msgspec.field(default_factory=_default_cameras)
    image_schema: str = "compressed"  # or "raw"
    pose_key: str = "uav_flight/tf"  # the flight service's body pose (arena frame)
    bricks_key: str = "perception/bricks"
    wall_key: str = "perception/wall"
    down_camera: str = "camera_down"  # its depth gives the ground height
    wall_prior: list[float] = msgspec.field(default_factory=lambda: [8.0, 12.0, 0.0])
    geofence: list[list[float]] = msgspec.field(default_factory=list)  # world xy polygon
    wall_hz: float = 2.0
    # accepted wall estimates averaged into the published pose: the W does not move, and one
    # view (e.g. from over a segment's far end) pins it down worse than a few together
    wall_window: int = 10
    # m/s: depth taken faster than this is left out of the wall: a pose stamped a little off
    # (the clock and the link lag) moves the wall along the flight by speed x lag
    wall_max_speed: float = 0.3
    use_marker: bool = True
    log_every_s: float = 5.0


def _mat(values: list[float], where: str) -> np.ndarray:
    T = np.asarray(values, np.float64)
    if T.shape != (16,) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{where}: expected 16 finite numbers (row-major 4x4), got {values}")
    return T.reshape(4, 4)


def camera_model(entry: CameraEntry) -> CameraModel | None:
    """The entry's calibration, or None when it has none (fx or fy <= 0)."""
    mount = _mat(entry.mount or _MOUNTS.get(entry.name, list(np.eye(4).ravel())), entry.name)
    if entry.fx <= 0 or entry.fy <= 0:
        return None
    return CameraModel(
        entry.width, entry.height, entry.fx, entry.fy, entry.cx, entry.cy, tuple(entry.dist), mount
    )


def mean_pose(poses: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    """The mean of (x, y, yaw) poses, the yaw as the direction of the summed unit vectors."""
    p = np.asarray(poses, float)
    yaw = float(np.arctan2(np.sin(p[:, 2]).sum(), np.cos(p[:, 2]).sum()))
    return float(p[:, 0].mean()), float(p[:, 1].mean()), yaw


def body_pose_at(history: list[tuple[float, np.ndarray]], t: float) -> np.ndarray | None:
    """The body pose at time `t` from (stamp, T_world_body) in arrival order: a frame is
    processed well after it was taken (render, transport, decode), and the UAV flies on
    meanwhile; projecting it from the latest pose puts every brick under where the UAV is
    now. Translation is interpolated between the poses around `t`, the rotation is the
    nearer one's; outside the history the nearest end; a frame without a stamp (0) or no
    history at all gets the latest pose."""
    if not history:
        return None
    if t <= 0.0:
        return history[-1][1]
    stamps = np.array([h[0] for h in history])
    k = int(np.searchsorted(stamps, t))
    if k == 0:
        return history[0][1]
    if k >= len(history):
        return history[-1][1]
    (t0, T0), (t1, T1) = history[k - 1], history[k]
    a = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
    T = (T0 if a < 0.5 else T1).copy()
    T[:3, 3] = (1.0 - a) * T0[:3, 3] + a * T1[:3, 3]
    return T


def body_speed_at(history: list[tuple[float, np.ndarray]], t: float, span: float = 0.5) -> float:
    """How fast the body moved (m/s) over the `span` s of history around time `t` (0 with
    fewer than two poses there)."""
    near = [(s, T[:3, 3]) for s, T in history if abs(s - t) <= 0.5 * span]
    if len(near) < 2 or near[-1][0] <= near[0][0]:
        return 0.0
    return float(np.linalg.norm(near[-1][1] - near[0][1]) / (near[-1][0] - near[0][0]))


def transform_matrix(tf: FrameTransform) -> np.ndarray:
    q = tf.rotation
    x, y, z, w = q.x, q.y, q.z, q.w
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    T = np.eye(4)
    T[:3, :3] = [
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ]
    T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return T


class UavPerceptionService(Service):
    name = "uav_perception"
    Config = UavPerceptionConfig

    def __init__(self, node, config: UavPerceptionConfig) -> None:  # noqa: ANN001
        super().__init__(node, config)
        if config.image_schema not in ("compressed", "raw"):
            raise ConfigError(
                f"services.uav_perception.image_schema: expected 'compressed' or 'raw', "
                f"got {config.image_schema!r}"
            )
        if len(config.wall_prior) != 3:
            raise ConfigError("services.uav_perception.wall_prior: expected [x, y, yaw]")
        self.models = {c.name: camera_model(c) for c in config.cameras}
        params = PipelineParams(use_marker=config.use_marker)
        self.pipes = {n: BrickPipeline(m, params) for n, m in self.models.items()}
        self.geofence = np.asarray(config.geofence, float) if config.geofence else None
        self.wall_pose = tuple(float(v) for v in config.wall_prior)
        self.wall_seen: deque[tuple[float, float, float]] = deque(maxlen=max(1, config.wall_window))
        self.depth: dict[str, tuple[float, np.ndarray]] = {}  # camera -> (stamp, latest depth)
        self.T_world_body: np.ndarray | None = None  # the latest
        self.poses: deque[tuple[float, np.ndarray]] = deque(maxlen=POSE_HISTORY)
        self.counts: Counter[str] = Counter()
        self._last_log = -1e9

    async def setup(self) -> None:
        n = self.node
        self.bricks_pub = n.publisher(n.key(self.config.bricks_key), BrickDetections)
        self.wall_pub = n.publisher(n.key(self.config.wall_key), WallMsg)
        img_type = CompressedImage if self.config.image_schema == "compressed" else RawImage
        self.image_subs = {
            c: n.subscribe(n.key(c, "image"), img_type, maxsize=1, policy=Policy.KEEP_LATEST)
            for c in self.pipes
        }
        self.depth_subs = {
            c: n.subscribe(n.key(c, "depth"), RawImage, maxsize=1, policy=Policy.KEEP_LATEST)
            for c in self.pipes
        }
        self.pose_sub = n.subscribe(
            n.key(self.config.pose_key), FrameTransform, maxsize=1, policy=Policy.KEEP_LATEST
        )
        if self.geofence is None:
            self.log.warning("no geofence configured: wall candidates are not checked against one")

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._follow_pose())
            for c in self.pipes:
                tg.create_task(self._follow_depth(c))
                tg.create_task(self._camera_loop(c))
            tg.create_task(self._wall_loop())

    def _count(self, reason: str) -> None:
        self.counts[reason] += 1
        now = self.node.clock.now()
        if now - self._last_log >= self.config.log_every_s:
            self._last_log = now
            self.log.warning(f"frames or candidates dropped so far: {dict(self.counts)}")

    async def _follow_pose(self) -> None:
        async for tf in self.pose_sub:
            self.T_world_body = transform_matrix(tf)
            self.poses.append((tf.timestamp.to_seconds(), self.T_world_body))

    async def _follow_depth(self, cam: str) -> None:
        async for msg in self.depth_subs[cam]:
            depth, why = decode_depth(msg)
            if depth is None:
                self._count(f"{cam}:{why}")
                self.depth.pop(cam, None)
            else:
                self.depth[cam] = (msg.timestamp.to_seconds(), depth)

    async def _camera_loop(self, cam: str) -> None:
        async for msg in self.image_subs[cam]:
            T_wb = body_pose_at(list(self.poses), msg.timestamp.to_seconds())
            try:
                out = await asyncio.to_thread(self.process, cam, msg, T_wb)
            except Exception as exc:  # noqa: BLE001 - a bad frame must not end the service
                self.log.exception(f"{cam}: frame failed: {type(exc).__name__}: {exc}")
                out = BrickDetections(timestamp=msg.timestamp, camera=cam, skipped="internal_error")
                self._count(f"{cam}:internal_error")
            self.bricks_pub.put(out)

    def process(
        self, cam: str, msg: CompressedImage | RawImage, T_world_body: np.ndarray | None = None
    ) -> BrickDetections:
        """One camera frame to a detections message (runs off the event loop); `T_world_body`
        is the body pose when the frame was taken (default: the latest)."""
        out = BrickDetections(timestamp=msg.timestamp, camera=cam, frame_id=msg.frame_id)
        rgb, why = decode_rgb(msg)
        if rgb is None:
            out.skipped = why or "undecodable_image"
            self._count(f"{cam}:{out.skipped}")
            return out
        model = self.models[cam]
        T_wb = self.T_world_body if T_world_body is None else T_world_body
        T_wc = None if T_wb is None or model is None else T_wb @ model.T_body_cam
        up_cam = None if T_wc is None else T_wc[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        res = self.pipes[cam].process(rgb, self.depth.get(cam, (0.0, None))[1], up_cam)
        out.reasons = dict(res.reasons)
        if res.skipped:
            out.skipped = res.skipped
            self._count(f"{cam}:{res.skipped}")
            return out
        if T_wc is None and res.detections:
            self._count(f"{cam}:no_pose")
        for d in res.detections:
            m = BrickDetectionMsg(
                type=d.type.value,
                corners_px=d.corners.ravel().tolist(),
                T_cam_brick=d.T_cam_brick.ravel().tolist(),
                cov_cam=d.cov_cam.ravel().tolist(),
                yaw_sigma=d.yaw_sigma,
                reproj_px=d.reproj_px,
            )
            if T_wc is not None:
                p, cov, yaw, _ = to_world(d, T_wc)
                m.in_world, m.position, m.cov_world, m.yaw = (
                    True,
                    p.tolist(),
                    cov.ravel().tolist(),
                    yaw,
                )
            out.detections.append(m)
        return out

    async def _wall_loop(self) -> None:
        async for _ in self.node.clock.every(1.0 / self.config.wall_hz):
            try:
                msg = await asyncio.to_thread(self.wall_once)
            except Exception as exc:  # noqa: BLE001 - bad depth must not end the service
                self.log.exception(f"wall localisation failed: {type(exc).__name__}: {exc}")
                self._count("wall:internal_error")
                continue
            if msg is not None:
                self.wall_pub.put(msg)

    def wall_once(self) -> WallMsg | None:
        """Localise the wall from the latest depth of every camera, each seen from the body
        pose at its stamp (as the brick frames: the UAV flies on while a frame is on its way);
        None without a pose."""
        if self.T_world_body is None:
            return None
        poses = list(self.poses)
        views, down, moving = [], None, 0
        for cam, (stamp, depth) in list(self.depth.items()):
            model = self.models.get(cam)
            T_wb = body_pose_at(poses, stamp) if poses else self.T_world_body
            if model is None or T_wb is None or depth.shape != (model.height, model.width):
                continue
            if body_speed_at(poses, stamp) > self.config.wall_max_speed:
                moving += 1
                continue
            view = DepthView(depth, model, T_wb @ model.T_body_cam)
            views.append(view)
            if cam == self.config.down_camera:
                down = view
        est = localise_wall(views, self.wall_pose, self.geofence, down=down)  # type: ignore[arg-type]
        msg = WallMsg(timestamp=Time.from_seconds(self.node.clock.now()), reasons=dict(est.reasons))
        if moving:
            msg.reasons["moving"] = moving
        if est.pose is not None:
            self.wall_seen.append(est.pose)
            self.wall_pose = mean_pose(list(self.wall_seen))
            msg.found = True
        msg.x, msg.y, msg.yaw = self.wall_pose
        msg.segments = [
            WallSegmentMsg(start=a.tolist(), end=b.tolist(), model_index=k)
            for a, b, k in est.centrelines
        ]
        return msg
