"""The world service over real Zenoh sessions on loopback: clock, ground truth, peer RPCs."""

from __future__ import annotations

import asyncio
import contextlib

import numpy as np
import pytest

from runtime import Node, Policy, RemoteError, keys
from runtime.errors import ConfigError
from runtime.messages import Clock
from runtime.testing import loopback_config, running
from services.sim import messages as m
from services.sim.geometry import pose, yaw_of
from services.sim.service import WorldService, WorldServiceConfig

pytestmark = pytest.mark.timeout(60)

HOST = "127.0.0.83"  # this helper's loopback allotment: 127.0.0.80-89, ports 24000-24999


def free_port(host: str, lo: int, hi: int) -> int:
    import socket

    for port in range(lo, hi):
        with socket.socket() as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no free port on {host} in {lo}..{hi}")


@contextlib.asynccontextmanager
async def node_pair(host: str):
    """Two sessions on the allotted address and ports, the second connected to the first."""
    ep = f"tcp/{host}:{free_port(host, 24300, 24400)}"
    ep_b = f"tcp/{host}:{free_port(host, 24400, 24500)}"
    async with Node.open(loopback_config(listen=[ep]), name="a") as a:
        async with Node.open(loopback_config(listen=[ep_b], connect=[ep]), name="b") as b:
            await asyncio.sleep(0.3)
            yield a, b


def key(node, s: str) -> str:
    return node.key(s, robot="sim")


async def call(node, k: str, req, resp_type):
    """An RPC that waits for the service's queryable to reach this session (declarations
    take a moment to propagate after the service starts)."""
    from runtime import RpcTimeout

    for _ in range(50):
        try:
            return await node.call(k, req, resp_type, timeout=2.0)
        except RpcTimeout:
            await asyncio.sleep(0.1)
    return await node.call(k, req, resp_type, timeout=2.0)


def test_clock_runs_at_the_real_time_factor_and_truth_lists_every_brick():
    async def go():
        async with node_pair(HOST) as (a, b):
            clock = b.subscribe(
                keys.sim_clock(b.namespace), Clock, maxsize=1, policy=Policy.KEEP_LATEST
            )
            truth = b.subscribe(key(b, m.TRUTH), m.WorldTruth, maxsize=1, policy=Policy.KEEP_LATEST)
            await asyncio.sleep(0.2)
            async with running(WorldService, WorldServiceConfig(rate=10.0, step=0.01), a):
                first = await clock.recv(timeout=5.0)
                loop = asyncio.get_running_loop()
                t0 = loop.time()
                await asyncio.sleep(1.0)
                last = await clock.recv(timeout=5.0)
                elapsed = loop.time() - t0
                sim_dt = last.time.to_seconds() - first.time.to_seconds()
                assert sim_dt / elapsed == pytest.approx(10.0, rel=0.35)
                gt = await truth.recv(timeout=5.0)
                assert len(gt.bricks) == 91
                assert {b.status for b in gt.bricks} == {"pile"}
                assert {r.name for r in gt.robots} == {"ugv", "uav"}

    asyncio.run(go())


def test_uav_peer_picks_a_brick_and_places_it_on_the_wall_and_it_scores():
    async def go():
        async with node_pair(HOST) as (a, b):
            events = b.subscribe(key(b, m.EVENTS), m.WorldEvent, maxsize=16)
            await asyncio.sleep(0.2)
            async with running(WorldService, WorldServiceConfig(rate=0.0), a) as svc:
                gt = await call(b, key(b, m.RPC_TRUTH), m.ScoreRequest(), m.WorldTruth)
                red = next(x for x in gt.bricks if x.id.startswith("uav-R"))
                T_brick = m.from_pose(red.pose)
                top = T_brick @ np.array([0.0, 0.0, 0.1, 1.0])
                body = pose(top[0], top[1], top[2] + 0.4, yaw_of(T_brick))
                r = await call(
                    b,
                    key(b, m.RPC_SET_UAV),
                    m.SetUav(pose=m.to_pose(body), gripper=True),
                    m.WorldReply,
                )
                assert r.holding == red.id and r.events[0].what == "grasped"
                sid, _, T_slot = next(
                    s
                    for s in svc.world.scene.slots
                    if s[0].startswith("uav-") and s[1].value == "R"
                )
                above = T_slot @ pose(0.0, 0.0, 0.05 + 0.1 + 0.4)
                await call(b, key(b, m.RPC_SET_UAV), m.SetUav(pose=m.to_pose(above)), m.WorldReply)
                r = await call(
                    b,
                    key(b, m.RPC_SET_UAV),
                    m.SetUav(pose=m.to_pose(above), gripper=False),
                    m.WorldReply,
                )
                assert r.holding == "" and r.events[0].what == "placed"
                placed = m.from_pose(r.events[0].pose)
                np.testing.assert_allclose(placed[:3, 3], T_slot[:3, 3], atol=1e-6)
                s = await call(b, key(b, m.RPC_SCORE), m.ScoreRequest(), m.ScoreReply)
                assert s.matched == {sid: red.id} and s.points == 3 and s.placed == 1
                seen = [await events.recv(timeout=2.0) for _ in range(2)]
                assert [e.what for e in seen] == ["grasped", "placed"]

    asyncio.run(go())


def test_ugv_arm_tcp_is_taken_in_the_arm_base_frame_on_the_mount():
    async def go():
        async with node_pair(HOST) as (a, b):
            cfg = WorldServiceConfig(rate=0.0, ugv_arm_mount=[0.3, 0.0, 0.5, 0.0])
            async with running(WorldService, cfg, a) as svc:
                base = pose(-12.0, -11.0, 0.0, 0.4)
                await call(
                    b,
                    key(b, m.RPC_SET_ROBOT_POSE),
                    m.SetRobotPose(robot="ugv", pose=m.to_pose(base)),
                    m.WorldReply,
                )
                await call(
                    b,
                    key(b, m.RPC_SET_TCP),
                    m.SetTcp(pose=m.to_pose(pose(0.8, 0.1, -0.2))),
                    m.WorldReply,
                )
                tcp = svc.world.tcp_world("ugv_gripper")
                np.testing.assert_allclose(
                    tcp, base @ pose(0.3, 0.0, 0.5) @ pose(0.8, 0.1, -0.2), atol=1e-9
                )
                with pytest.raises(RemoteError, match="unknown robot 'boat'"):
                    await call(
                        b, key(b, m.RPC_SET_ROBOT_POSE), m.SetRobotPose(robot="boat"), m.WorldReply
                    )

    asyncio.run(go())


def test_bad_world_config_fails_setup_with_a_clear_error():
    async def go():
        async with node_pair(HOST) as (a, _b):
            with pytest.raises(ConfigError, match="need rate >= 0"):
                async with running(WorldService, WorldServiceConfig(rate=-1.0), a):
                    pass
            with pytest.raises(
                ConfigError, match="scene: expected arena, ugv_wall or uav_wall, got 'moon'"
            ):
                async with running(WorldService, WorldServiceConfig(scene="moon"), a):
                    pass

    asyncio.run(go())


def test_world_cameras_and_wrist_lidar_come_out_as_the_devices_give_them():
    import socket

    import cv2

    from runtime.foxglove import CompressedImage, RawImage
    from services.sim.sensors import CameraSimConfig, LidarSimConfig
    from services.sim.vlp16_packets import decode

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.84", free_port("127.0.0.84", 24500, 24600)))
    sock.settimeout(5.0)
    port = sock.getsockname()[1]
    cam = CameraSimConfig(
        name="camera_down",
        robot="uav",
        width=320,
        height=240,
        fx=230.0,
        fy=230.0,
        cx=160.0,
        cy=120.0,
        period=0.1,
    )
    lidar = LidarSimConfig(to=f"127.0.0.84:{port}", mount=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    cfg = WorldServiceConfig(rate=1.0, uav_start=[10.0, -14.0, 0.0], cameras=[cam], lidar=lidar)

    async def go():
        async with node_pair(HOST) as (a, b):
            img = b.subscribe(
                b.key("camera_down", "image", robot="uav"),
                CompressedImage,
                maxsize=1,
                policy=Policy.KEEP_LATEST,
            )
            depth = b.subscribe(
                b.key("camera_down", "depth", robot="uav"),
                RawImage,
                maxsize=1,
                policy=Policy.KEEP_LATEST,
            )
            await asyncio.sleep(0.2)
            async with running(WorldService, cfg, a) as svc:
                # Hover 3 m over the UAV pile, and hold the UGV's wrist over open ground.
                over = svc.world.scene.uav_pile_pose @ pose(0.0, 0.0, 3.0)
                await call(b, key(b, m.RPC_SET_UAV), m.SetUav(pose=m.to_pose(over)), m.WorldReply)
                await call(
                    b,
                    key(b, m.RPC_SET_TCP),
                    m.SetTcp(pose=m.to_pose(pose(0.5, 0.0, 0.5))),
                    m.WorldReply,
                )
                for _ in range(2):  # the second frame is certainly rendered from the new pose
                    jpg = await img.recv(timeout=10.0)
                    d = await depth.recv(timeout=10.0)
                bgr = cv2.imdecode(np.frombuffer(jpg.data, np.uint8), cv2.IMREAD_COLOR)
                assert bgr.shape == (240, 320, 3) and jpg.format == "jpeg"
                assert d.encoding == "16UC1" and (d.width, d.height, d.step) == (320, 240, 640)
                mm = np.frombuffer(d.data, "<u2").reshape(240, 320)
                assert 2500 < np.median(mm[mm > 0]) < 3100  # brick tops and ground, 2.8-3 m below
                packets = await asyncio.to_thread(lambda: [sock.recv(2048) for _ in range(225)])
                assert all(len(p) == 1206 for p in packets)
                # A revolution from the wrist 1 m above open ground sees the ground all round.
                assert max(len(decode(packets[i : i + 75])) for i in (0, 75, 150)) > 3000

    try:
        asyncio.run(go())
    finally:
        sock.close()
