"""The world publishes every sensor's pose (foxglove.FrameTransform, arena -> sensor) over Zenoh,
and it matches the truth: the robot's pose, the arm mount, the TCP and the sensor mount."""

from __future__ import annotations

import asyncio
import contextlib
import socket

import numpy as np
import pytest

from runtime import Node, Policy
from runtime.foxglove import FrameTransform
from runtime.testing import loopback_config, running
from services.sim import messages as m
from services.sim.geometry import matrix_from_quat, pose
from services.sim.sensors import CameraSimConfig, LidarSimConfig, mount_matrix
from services.sim.service import WorldService, WorldServiceConfig

pytestmark = pytest.mark.timeout(60)

HOST = "127.0.0.88"  # sim allotment 127.0.0.80-89


def free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@contextlib.asynccontextmanager
async def node_pair():
    ep = f"tcp/{HOST}:{free_port(HOST)}"
    async with Node.open(loopback_config(listen=[ep]), name="a") as a:
        async with Node.open(loopback_config(connect=[ep]), name="b") as b:
            await asyncio.sleep(0.3)
            yield a, b


def as_matrix(tf: FrameTransform) -> np.ndarray:
    T = np.eye(4)
    q = tf.rotation
    T[:3, :3] = matrix_from_quat(q.x, q.y, q.z, q.w)
    T[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
    return T


async def until(sub, pred, timeout: float = 10.0):
    """The first message that satisfies `pred` (earlier ones may predate a command)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while True:
        msg = await sub.recv(timeout=max(end - loop.time(), 0.1))
        if pred(msg):
            return msg


def test_the_world_publishes_the_ugv_lidar_and_camera_poses_and_they_match_the_truth():
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the LiDAR's packets land here
    udp.bind((HOST, 0))
    lidar_mount = [0.02, -0.03, -0.15, 0.1, -0.2, 0.3]
    cam_mount = [0.05, 0.0, -0.1, np.pi, 0.1, -0.2]
    cam = CameraSimConfig(name="camera", robot="ugv", attach="tcp", mount=cam_mount,
                          width=160, height=120, fx=115.0, fy=115.0, cx=80.0, cy=60.0,
                          period=0.5, depth=False)  # fmt: skip
    lidar = LidarSimConfig(to=f"{HOST}:{udp.getsockname()[1]}", mount=lidar_mount, period=0.5)
    arm = [0.35, 0.0, 0.55, 0.2]
    cfg = WorldServiceConfig(rate=1.0, ugv_arm_mount=arm, cameras=[cam], lidar=lidar,
                             sensor_pose_period=0.05)  # fmt: skip
    tcp = pose(0.6, -0.1, 0.4, 0.5)  # the arm's TCP in its base frame

    async def go():
        async with node_pair() as (a, b):
            subs = {
                s: b.subscribe(
                    b.key(s, "pose", robot="ugv"),
                    FrameTransform,
                    maxsize=4,
                    policy=Policy.KEEP_LATEST,
                )  # fmt: skip
                for s in ("lidar", "camera")
            }
            await asyncio.sleep(0.2)
            async with running(WorldService, cfg, a) as svc:
                robot = svc.world.robots["ugv"].copy()
                from runtime import RpcTimeout

                for _ in range(50):
                    try:
                        await b.call(b.key(m.RPC_SET_TCP, robot="sim"),
                                     m.SetTcp(pose=m.to_pose(tcp)), m.WorldReply, timeout=2.0)  # fmt: skip
                        break
                    except RpcTimeout:
                        await asyncio.sleep(0.1)
                base_tcp = robot @ pose(*arm) @ tcp
                want = {
                    "lidar": base_tcp @ mount_matrix(lidar_mount, "lidar"),
                    "camera": base_tcp @ mount_matrix(cam_mount, "camera"),
                }
                frames = {"lidar": "lidar", "camera": "camera_optical"}
                for s, T in want.items():
                    tf = await until(
                        subs[s], lambda tf, T=T: np.allclose(as_matrix(tf), T, atol=1e-6)
                    )
                    assert (tf.parent_frame_id, tf.child_frame_id) == ("arena", frames[s])
                    assert tf.timestamp.to_seconds() > 0
                    # and it keeps coming, unchanged while nothing moves
                    nxt = await subs[s].recv(timeout=5.0)
                    np.testing.assert_allclose(as_matrix(nxt), T, atol=1e-6)
                # the TCP moves: the next poses follow it
                tcp2 = pose(0.3, 0.2, 0.6, -0.4)
                await b.call(b.key(m.RPC_SET_TCP, robot="sim"), m.SetTcp(pose=m.to_pose(tcp2)),
                             m.WorldReply, timeout=5.0)  # fmt: skip
                T2 = robot @ pose(*arm) @ tcp2 @ mount_matrix(lidar_mount, "lidar")
                await until(subs["lidar"], lambda tf: np.allclose(as_matrix(tf), T2, atol=1e-6))

    try:
        asyncio.run(go())
    finally:
        udp.close()
