"""The perception service over real Zenoh sessions on loopback: clouds in, RPC answers out."""

from __future__ import annotations

import asyncio
import time

import cv2
import msgspec
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from runtime import RemoteError
from runtime.foxglove import CompressedImage, FrameTransform, PointCloud
from runtime.messages import Pose, Quaternion, Time, Vector3
from runtime.testing import node_pair, running
from services.sim.camera import Intrinsics, render_rgbd
from services.sim.geometry import frame_transform, look_at
from services.sim.lidar import Vlp16Sim
from services.sim.scenes import ugv_scan_pose, ugv_wall_scene
from services.ugv_perception.messages import (
    Align,
    AlignResult,
    BrickGuessMsg,
    Capture,
    CaptureResult,
    DetectMarker,
    DetectPile,
    MarkerResult,
    PileResult,
)
from services.ugv_perception.model import yaw_of
from services.ugv_perception.service import PerceptionConfig, PerceptionService

pytestmark = pytest.mark.timeout(90)


def vec(T) -> Vector3:
    return Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3]))


def quat(T) -> Quaternion:
    q = [float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat()]
    return Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def cloud_msg(points5: np.ndarray, T: np.ndarray, stamp: float) -> PointCloud:
    a = np.zeros(
        len(points5), dtype=[(k, "<f4") for k in ("x", "y", "z", "intensity", "ring", "time")]
    )
    for i, k in enumerate(("x", "y", "z", "intensity", "ring")):
        a[k] = points5[:, i]
    pose = Pose(position=vec(T), orientation=quat(T))
    return PointCloud.from_array(a, Time.from_seconds(stamp), "velodyne", pose)


def xyzyaw(T):
    return [float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), float(yaw_of(T))]


def test_align_rpc_answers_with_corrected_poses_and_reasons(small_pile):
    scene, scan, guess = small_pile
    from .conftest import rot_x  # noqa: F401  (same sweep as the fixture)

    lidar = Vlp16Sim(scene, noise_sigma=0.03, seed=3)
    T0 = ugv_scan_pose(scene, "pile")
    clouds = []
    for tilt in np.linspace(-25.0, 25.0, 30):
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ rot_x(np.deg2rad(tilt))
        clouds.append(cloud_msg(lidar.points(T), T, 0.1 * len(clouds)))
    req = Align(target="pile", pose=xyzyaw(guess.pose),
                bricks=[BrickGuessMsg(id=b.id, type=b.type.value, pose=xyzyaw(b.pose))
                        for b in guess.bricks])  # fmt: skip

    async def main():
        async with node_pair() as (a, b):
            async with running(PerceptionService, PerceptionConfig(), a):
                await asyncio.sleep(0.3)
                empty = await b.call(b.key("perception/rpc/align"), req, AlignResult, timeout=10)
                assert not empty.found and "no LiDAR cloud" in empty.reason
                pub = b.publisher(b.key("lidar/points"), PointCloud, block=True)
                for c in clouds:
                    pub.put(c)
                    await asyncio.sleep(0.02)
                await asyncio.sleep(0.5)
                res = await b.call(b.key("perception/rpc/align"), req, AlignResult, timeout=60)
                bad = await b.call(b.key("perception/rpc/align"),
                                   Align(target="pile", pose=[1.0, 2.0], bricks=req.bricks),
                                   AlignResult, timeout=10)  # fmt: skip
                none = await b.call(
                    b.key("perception/rpc/align"),
                    Align(target="pile", pose=req.pose),
                    AlignResult,
                    timeout=10,
                )
                odd = await b.call(b.key("perception/rpc/align"),
                                   Align(target="pile", pose=req.pose, bricks=[
                                       BrickGuessMsg(id="x", type="Q", pose=[0, 0, 0.1, 0])]),
                                   AlignResult, timeout=10)  # fmt: skip
                pile = await b.call(
                    b.key("perception/rpc/detect_pile"),
                    DetectPile(guess=[0.0, 0.0, 0.0]),
                    PileResult,
                    timeout=30,
                )
                return res, bad, none, odd, pile

    res, bad, none, odd, pile = asyncio.run(main())
    assert res.found, res.reason
    assert np.linalg.norm(np.array(res.pose[:2]) - scene.ugv_pile_pose[:2, 3]) < 0.05
    assert {e.id for e in res.bricks} == {b.id for b in guess.bricks}
    assert not bad.found and "4 finite numbers" in bad.reason
    assert not none.found and "no bricks" in none.reason
    assert not odd.found and "unknown type" in odd.reason
    assert not pile.found and pile.reason  # 6 bricks are no 5.8 x 4 m pile


def test_marker_rpc_from_published_images():
    scene = ugv_wall_scene(0, n_built=0)
    Tm = scene.ugv_marker_pose
    K = Intrinsics()

    def at(x, y, z=0.0):
        return (Tm @ np.array([x, y, z, 1.0]))[:3]

    frames = []
    for k, t in enumerate([(0.2, 0.2), (1.5, -0.2), (3.0, -0.2), (-0.2, 1.5), (-0.2, 3.0)]):
        T = look_at(at(-1.5, -1.5, 2.0), at(*t))
        rgb, _ = render_rgbd(scene, T, K, seed=k)
        tf = FrameTransform(parent_frame_id="arena", child_frame_id="wrist_camera",
                            translation=vec(T), rotation=quat(T))  # fmt: skip
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, 90])  # fmt: skip
        img = CompressedImage(frame_id="camera_optical", format="jpeg", data=jpg.tobytes())
        frames.append((tf, img))

    async def main():
        async with node_pair() as (a, b):
            cfg = PerceptionConfig(image_every=0.0)
            async with running(PerceptionService, cfg, a) as svc:
                await asyncio.sleep(0.3)
                none = await b.call(b.key("perception/rpc/detect_marker"), DetectMarker(),
                                    MarkerResult, timeout=10)  # fmt: skip
                pose_pub = b.publisher(b.key("camera/pose"), FrameTransform, block=True)
                img_pub = b.publisher(b.key("camera/image"), CompressedImage, block=True)
                for tf, img in frames:
                    pose_pub.put(tf)
                    await asyncio.sleep(0.1)
                    img_pub.put(img)
                    for _ in range(100):  # the service takes one image at a time
                        await asyncio.sleep(0.05)
                        if len(svc._marker._items) >= frames.index((tf, img)) + 1:
                            break
                res = await b.call(b.key("perception/rpc/detect_marker"), DetectMarker(),
                                   MarkerResult, timeout=10)  # fmt: skip
                return none, res

    none, res = asyncio.run(main())
    assert not none.found and "marker points" in none.reason
    assert res.found, res.reason
    assert np.linalg.norm(np.array(res.pose[:2]) - Tm[:2, 3]) < 0.03


def test_a_sweep_keeps_the_clouds_taken_standing_still_and_aligns_on_them(small_pile):
    """Clouds without a pose of their own are paired with lidar/pose at their stamp: while the
    scanner moves they are dropped; `capture` answers once enough still ones came in; `align`
    with `since` uses those."""
    from .conftest import rot_x

    scene, _, guess = small_pile
    lidar = Vlp16Sim(scene, noise_sigma=0.03, seed=4)
    T0 = ugv_scan_pose(scene, "pile")
    stops = []
    for tilt in (-20.0, 0.0, 20.0):
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ rot_x(np.deg2rad(tilt))
        stops.append((T, lidar.points(T)))
    req = Align(target="pile", pose=xyzyaw(guess.pose),
                bricks=[BrickGuessMsg(id=b.id, type=b.type.value, pose=xyzyaw(b.pose))
                        for b in guess.bricks])  # fmt: skip

    async def main():
        async with node_pair() as (a, b):
            cfg = PerceptionConfig(still_window=0.15)
            async with running(PerceptionService, cfg, a):
                await asyncio.sleep(0.3)
                pose_pub = b.publisher(b.key("lidar/pose"), FrameTransform, block=True)
                pts_pub = b.publisher(b.key("lidar/points"), PointCloud, block=True)

                async def stream(T_of, points, seconds):
                    """Poses at 50 Hz and a cloud (identity pose) every 0.1 s."""
                    t_end, k = time.time() + seconds, 0
                    while time.time() < t_end:
                        now = time.time()
                        tf = frame_transform(T_of(now), Time.from_seconds(now), "arena", "lidar")
                        pose_pub.put(tf)
                        if k % 5 == 4:
                            pts_pub.put(cloud_msg(points, np.eye(4), now))
                        k += 1
                        await asyncio.sleep(0.02)

                def call(key, msg, typ, timeout=30):
                    return b.call(b.key(key), msg, typ, timeout=timeout)

                # moving: the scanner slides 0.5 m/s along x, every cloud is dropped
                T_first = stops[0][0]

                def sliding(t, t0=time.time()):
                    T = T_first.copy()
                    T[0, 3] += 0.5 * (t - t0)
                    return T

                cap = asyncio.create_task(call("perception/rpc/capture", Capture(revolutions=2, timeout=1.0), CaptureResult))  # fmt: skip
                await stream(sliding, stops[0][1], 1.2)
                moving = await cap
                since = time.time()
                still = []
                for T, points in stops:
                    cap = asyncio.create_task(call("perception/rpc/capture", Capture(revolutions=3), CaptureResult))  # fmt: skip
                    while not cap.done():
                        await stream(lambda t, T=T: T, points, 0.2)
                    still.append(await cap)
                res = await call("perception/rpc/align", msgspec.structs.replace(req, since=since), AlignResult, 60)  # fmt: skip
                with pytest.raises(RemoteError, match="revolutions must be") as info:
                    await call("perception/rpc/capture", Capture(revolutions=0), CaptureResult)
                assert info.value.kind == "ValueError"
                return moving, still, res

    moving, still, res = asyncio.run(main())
    assert not moving.found and moving.clouds == 0 and moving.moving >= 3, moving
    assert "the scanner moved" in moving.reason
    # the first cloud after the jump to a stop still has the jump in its window
    assert all(c.found and c.clouds >= 3 and c.moving <= 1 for c in still), still
    assert res.found, res.reason
    assert np.linalg.norm(np.array(res.pose[:2]) - scene.ugv_pile_pose[:2, 3]) < 0.05
