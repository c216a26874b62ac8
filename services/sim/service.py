"""The world service: the simulated arena as a runtime service.

Publishes `bw/sim/clock` at a real-time factor (1x, 10x, or as fast as possible with
rate = 0), the ground truth on `bw/sim/world/truth` (for scoring and evaluation, never for
perception) and brick events on `bw/sim/world/events`; the hardware peers move robots and
grippers through RPCs under `bw/sim/world/rpc/`. Every simulated sensor's pose goes out as a
`foxglove.FrameTransform` arena -> sensor on `bw/<robot>/<camera name>/pose` and
`bw/<robot>/lidar/pose` (what the robot's own localisation and arm kinematics would give).
"""

from __future__ import annotations

import asyncio
import time

import msgspec

from runtime import Service, keys
from runtime.errors import ConfigError
from runtime.foxglove import CompressedImage, FrameTransform, RawImage
from runtime.messages import Clock, Time
from services.sim import messages as m
from services.sim.geometry import frame_transform, pose
from services.sim.scoring import ScoringConfig, score
from services.sim.sensors import (
    CameraSimConfig,
    LidarSimConfig,
    camera_messages,
    check,
    intrinsics,
    sensor_pose,
)
from services.sim.state import Event, WorldConfig, WorldState

SIM_ROBOT = "sim"


class WorldServiceConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    arena: str = ""  # arena TOML ([arena] table); "" = the default arena with `seed`
    ugv_blueprint: str = ""  # blueprint text file (competition form); "" = drawn from `seed`
    uav_blueprint: str = ""  # the same for the UAV wall, 21 tokens per layer
    seed: int = 0
    scene: str = "arena"  # arena | ugv_wall (a partly built UGV wall) | uav_wall (bricks on the W)
    rate: float = 1.0  # real-time factor; 0 = as fast as possible
    step: float = 0.01  # s of sim time per step (and per clock message)
    truth_period: float = 0.1  # s of sim time between ground-truth messages
    start_time: float = 0.0  # sim time at start, s
    ugv_arm_mount: list[float] = msgspec.field(default_factory=lambda: [0.35, 0.0, 0.55, 0.0])
    uav_gripper_offset: float = 0.4  # m from the UAV body down to the magnet
    ugv_start: list[float] = msgspec.field(default_factory=lambda: [-14.0, -8.0, 0.0])
    uav_start: list[float] = msgspec.field(default_factory=lambda: [14.0, -8.0, 0.0])
    world: WorldConfig = msgspec.field(default_factory=WorldConfig)
    scoring: ScoringConfig = msgspec.field(default_factory=ScoringConfig)
    cameras: list[CameraSimConfig] = msgspec.field(default_factory=list)
    lidar: LidarSimConfig = msgspec.field(default_factory=LidarSimConfig)
    sensor_pose_period: float = 0.05  # s of sim time between sensor pose messages


def build_world(cfg: WorldServiceConfig) -> WorldState:
    """The world state a config describes (pure; raises SceneError/ConfigError)."""
    from services.sim import scenes
    from services.sim.config import load_arena

    if cfg.arena:
        _, scene = load_arena(cfg.arena)
    elif cfg.scene == "arena":
        scene = scenes.arena(cfg.seed)
    elif cfg.scene == "ugv_wall":
        scene = scenes.ugv_wall_scene(cfg.seed)
    elif cfg.scene == "uav_wall":
        scene, _ = scenes.uav_wall_view(cfg.seed)
    else:
        raise ConfigError(
            f"services.world.scene: expected arena, ugv_wall or uav_wall, got {cfg.scene!r}"
        )
    if cfg.ugv_blueprint or cfg.uav_blueprint:
        from services.sim.config import read_blueprint
        from services.sim.layout import uav_wall_slots, ugv_wall_slots
        from services.vocab import UAV_WALL_HEIGHT

        ugv = [s for s in scene.slots if s[0].startswith("ugv-")]
        uav = [s for s in scene.slots if s[0].startswith("uav-")]
        if cfg.ugv_blueprint:
            ugv = ugv_wall_slots(scene.ugv_marker_pose, read_blueprint(cfg.ugv_blueprint, 7))
        if cfg.uav_blueprint:
            layers = read_blueprint(cfg.uav_blueprint, 21)
            uav = uav_wall_slots(scene.uav_wall_segments, layers, UAV_WALL_HEIGHT)
        scene.slots = ugv + uav
    world = WorldState(scene, cfg.world)
    for name, xyyaw in (("ugv", cfg.ugv_start), ("uav", cfg.uav_start)):
        if len(xyyaw) != 3:
            raise ConfigError(f"services.world.{name}_start: expected [x, y, yaw], got {xyyaw}")
        world.robots[name] = pose(xyyaw[0], xyyaw[1], 0.0, xyyaw[2])
    world.set_tcp("uav_gripper", pose(0.0, 0.0, -cfg.uav_gripper_offset))
    if len(cfg.ugv_arm_mount) == 4:  # until the arm peer reports: a home pose above the base
        world.set_tcp("ugv_gripper", pose(*cfg.ugv_arm_mount) @ pose(0.5, 0.0, 0.4))
    return world


def truth_message(world: WorldState, t: float) -> m.WorldTruth:
    return m.WorldTruth(
        timestamp=Time.from_seconds(t),
        bricks=[
            m.BrickTruth(id=b.id, type=b.type.value, status=b.status, pose=m.to_pose(b.pose))
            for b in world.scene.bricks
        ],
        robots=[m.RobotTruth(name=n, pose=m.to_pose(T)) for n, T in world.robots.items()],
        holders=[
            m.HolderTruth(name=n, magnet=h.magnet, brick=h.brick or "")
            for n, h in world.holders.items()
        ],
    )


class WorldService(Service):
    name = "world"
    Config = WorldServiceConfig

    async def setup(self) -> None:
        c = self.config
        if c.rate < 0 or c.step <= 0 or c.truth_period <= 0 or c.sensor_pose_period <= 0:
            raise ConfigError(
                f"services.world: need rate >= 0, step > 0, truth_period > 0, "
                f"sensor_pose_period > 0 (got {c.rate}, {c.step}, {c.truth_period}, "
                f"{c.sensor_pose_period})"
            )
        if len(c.ugv_arm_mount) != 4:
            raise ConfigError(
                f"services.world.ugv_arm_mount: expected [x, y, z, yaw], got {c.ugv_arm_mount}"
            )
        mounts = [check(cam, f"services.world.cameras[{i}]") for i, cam in enumerate(c.cameras)]
        self.world = build_world(c)
        self.t = c.start_time
        self._tick = asyncio.Event()
        self._mount = pose(*c.ugv_arm_mount)
        node = self.node
        key = lambda s: node.key(s, robot=SIM_ROBOT)  # noqa: E731
        self._clock = node.publisher(keys.sim_clock(node.namespace), Clock, express=True)
        self._truth = node.publisher(key(m.TRUTH), m.WorldTruth)
        self._events = node.publisher(key(m.EVENTS), m.WorldEvent, block=True)
        node.serve(key(m.RPC_SET_ROBOT_POSE), m.SetRobotPose, self._set_robot_pose)
        node.serve(key(m.RPC_SET_TCP), m.SetTcp, self._set_tcp)
        node.serve(key(m.RPC_SET_UAV), m.SetUav, self._set_uav)
        node.serve(key(m.RPC_SCORE), m.ScoreRequest, self._score)
        node.serve(key(m.RPC_TRUTH), m.ScoreRequest, self._truth_rpc)
        self._sensors = [
            self._camera_loop(cam, T) for cam, T in zip(c.cameras, mounts, strict=True)
        ]
        # (robot, key node, attach, mount, child frame) of every sensor whose pose goes out
        poses = [
            (cam.robot, cam.name, cam.attach, T, f"{cam.name}_optical")
            for cam, T in zip(c.cameras, mounts, strict=True)
        ]
        if c.lidar.to:
            from services.sim.vlp16_peer import parse_endpoint

            try:
                dest = parse_endpoint(c.lidar.to, "services.world.lidar.to")
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            lidar_mount = check(c.lidar, "services.world.lidar")
            self._sensors.append(self._lidar_loop(c.lidar, lidar_mount, dest))
            poses.append((c.lidar.robot, "lidar", c.lidar.attach, lidar_mount, "lidar"))
        if poses:
            self._sensors.append(self._sensor_pose_loop(poses))
        self.log.info(
            f"world: {len(self.world.scene.bricks)} bricks, rate {c.rate:g}x, step {c.step:g} s"
        )

    async def run(self) -> None:
        c = self.config
        for coro in self._sensors:
            self.node.spawn(coro, name="world sensor")
        t0_wall, t0_sim = time.monotonic(), self.t
        next_truth = self.t
        while True:
            self.t += c.step
            if evs := self.world.step():
                self._reply(list(evs), None)  # (the events topic gets them)
            self._clock.put(Clock(time=Time.from_seconds(self.t), rate=c.rate))
            self._tick.set()
            self._tick = asyncio.Event()
            if self.t >= next_truth - 1e-9:
                self._truth.put(truth_message(self.world, self.t))
                next_truth += c.truth_period
            if c.rate > 0:
                ahead = t0_wall + (self.t - t0_sim) / c.rate - time.monotonic()
                if ahead < -1.0:  # more than a second behind: drop the debt, don't race
                    t0_wall, t0_sim = time.monotonic(), self.t
                await asyncio.sleep(max(ahead, 0.0))
            else:
                await asyncio.sleep(0)

    # --- sensors: render a snapshot of the world off the event loop, publish as devices do ---
    async def _until(self, t: float) -> None:
        while self.t < t - 1e-9:
            await self._tick.wait()

    async def _camera_loop(self, cam: CameraSimConfig, mount) -> None:
        from services.sim.camera import render_rgbd

        K = intrinsics(cam)
        node = self.node
        img_pub = node.publisher(node.key(cam.name, "image", robot=cam.robot), CompressedImage)
        depth_pub = node.publisher(node.key(cam.name, "depth", robot=cam.robot), RawImage)
        frame_id, n, t_next = f"{cam.name}_optical", 0, self.t
        while True:
            await self._until(t_next)
            stamp, scene = self.t, self.world.scene.copy()
            T = sensor_pose(self.world, cam.robot, cam.attach, mount)
            rgb, depth = await asyncio.to_thread(render_rgbd, scene, T, K, n)
            img, raw = camera_messages(
                rgb, depth if cam.depth else None, stamp, frame_id, cam.jpeg_quality
            )
            img_pub.put(img)
            if raw is not None:
                depth_pub.put(raw)
            n += 1
            t_next = max(t_next + cam.period, self.t)

    async def _sensor_pose_loop(self, sensors: list[tuple]) -> None:
        """Every sensor's T_arena_sensor as a FrameTransform, every sensor_pose_period."""
        node = self.node
        pubs = [
            (node.publisher(node.key(name, "pose", robot=robot), FrameTransform), attach, T, child)
            for robot, name, attach, T, child in sensors
        ]
        robots = [robot for robot, *_ in sensors]
        t_next = self.t
        while True:
            await self._until(t_next)
            stamp = Time.from_seconds(self.t)
            for (pub, attach, mount, child), robot in zip(pubs, robots, strict=True):
                pub.put(frame_transform(sensor_pose(self.world, robot, attach, mount), stamp,
                                        "arena", child))  # fmt: skip
            t_next = max(t_next + self.config.sensor_pose_period, self.t)

    async def _lidar_loop(self, cfg: LidarSimConfig, mount, dest: tuple[str, int]) -> None:
        import socket

        from services.sim.lidar import Vlp16Sim

        sim = await asyncio.to_thread(
            Vlp16Sim, self.world.scene, cfg.noise_sigma, cfg.max_range, self.config.seed
        )
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            t_next = self.t
            while True:
                await self._until(t_next)
                stamp, scene = self.t, self.world.scene.copy()
                T = sensor_pose(self.world, cfg.robot, cfg.attach, mount)
                us = int((stamp % 3600.0) * 1e6)

                def revolution(scene=scene, T=T, us=us) -> list[bytes]:
                    sim.set_scene(scene)
                    return sim.packets(T, t0_us=us)

                for p in await asyncio.to_thread(revolution):
                    sock.sendto(p, dest)
                t_next = max(t_next + cfg.period, self.t)
        finally:
            sock.close()

    # --- RPC handlers: one command, answered with what it caused --------------------------
    def _reply(self, events: list[Event | None], holder: str | None) -> m.WorldReply:
        out = []
        for ev in events:
            if ev is None:
                continue
            msg = m.WorldEvent(
                timestamp=Time.from_seconds(self.t),
                brick=ev.brick,
                what=ev.what,
                pose=m.to_pose(ev.pose),
            )
            self._events.put(msg)
            out.append(msg)
        holding = (self.world.holders[holder].brick or "") if holder else ""
        return m.WorldReply(events=out, holding=holding)

    async def _set_robot_pose(self, req: m.SetRobotPose) -> m.WorldReply:
        evs = self.world.set_robot_pose(req.robot, m.from_pose(req.pose))
        return self._reply(list(evs), None)

    async def _set_tcp(self, req: m.SetTcp) -> m.WorldReply:
        T = m.from_pose(req.pose)
        if req.holder == "ugv_gripper":
            T = self._mount @ T  # the arm's base sits on the UGV at the configured mount
        evs: list[Event | None] = list(self.world.set_tcp(req.holder, T))
        evs.append(None if req.magnet is None else self.world.set_magnet(req.holder, req.magnet))
        return self._reply(evs, req.holder)

    async def _set_uav(self, req: m.SetUav) -> m.WorldReply:
        # the plate rides up its compliant rods when pressed onto something
        tcp = pose(0.0, 0.0, -self.config.uav_gripper_offset + req.plate_lift)
        evs: list[Event | None] = list(
            self.world.set_robot_pose("uav", m.from_pose(req.pose), {"uav_gripper": tcp})
        )
        evs.append(
            None if req.gripper is None else self.world.set_magnet("uav_gripper", req.gripper)
        )
        return self._reply(evs, "uav_gripper")

    async def _score(self, req: m.ScoreRequest) -> m.ScoreReply:
        bricks = self.world.scene.bricks
        s = score(bricks, self.world.scene.slots, self.config.scoring)
        return m.ScoreReply(
            points=s.points,
            matched=s.matched,
            unmatched_bricks=s.unmatched_bricks,
            placed=sum(b.status == "placed" for b in bricks),
            dropped=sum(b.status == "dropped" for b in bricks),
        )

    async def _truth_rpc(self, req: m.ScoreRequest) -> m.WorldTruth:
        return truth_message(self.world, self.t)
