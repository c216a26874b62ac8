"""The perception and tracker services over real Zenoh sessions on loopback."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from runtime import Policy
from runtime.foxglove import FrameTransform, RawImage
from runtime.messages import Quaternion, Time, Vector3
from runtime.testing import node_pair, running
from services.tracking.messages import BrickTracks
from services.tracking.service import TrackerConfig, TrackerService
from services.uav_perception.messages import BrickDetections
from services.uav_perception.service import (
    CameraEntry,
    UavPerceptionConfig,
    UavPerceptionService,
    camera_model,
)
from services.vocab import BrickType

pytestmark = pytest.mark.timeout(60)


def _raw(img: np.ndarray, t: float) -> RawImage:
    h, w = img.shape[:2]
    return RawImage(
        timestamp=Time.from_seconds(t),
        frame_id="down",
        width=w,
        height=h,
        encoding="rgb8",
        step=3 * w,
        data=img.tobytes(),
    )


def _depth(depth: np.ndarray, t: float) -> RawImage:
    h, w = depth.shape
    mm = np.clip(depth * 1000, 0, 65535).astype("<u2")
    return RawImage(
        timestamp=Time.from_seconds(t),
        frame_id="down",
        width=w,
        height=h,
        encoding="16UC1",
        step=2 * w,
        data=mm.tobytes(),
    )


def test_three_frames_of_two_bricks_become_two_typed_tracks(synth) -> None:
    cfg = UavPerceptionConfig(
        cameras=[CameraEntry(name="camera_down"), CameraEntry(name="camera_left", fx=0.0)],
        image_schema="raw",
        use_marker=False,
        wall_hz=0.5,
    )
    T_world_body = np.eye(4)
    T_world_body[:3, 3] = (1.0, 2.0, 3.0)
    T_world_cam = T_world_body @ camera_model(cfg.cameras[0]).T_body_cam
    bricks = [
        synth.SynthBrick(BrickType.RED, 1.3, 2.2, 0.4),
        synth.SynthBrick(BrickType.BLUE, 0.4, 1.7, -0.2),
    ]
    img = synth.render(bricks, T_world_cam)
    depth = np.full(img.shape[:2], 2.8, np.float32)  # the patches are 2.8 m below

    async def main() -> tuple[list[BrickDetections], BrickTracks, BrickDetections]:
        async with node_pair() as (a, b):
            async with (
                running(UavPerceptionService, cfg, a),
                running(TrackerService, TrackerConfig(), a),
            ):
                tracks = b.subscribe(b.key("tracker/bricks"), BrickTracks, maxsize=16)
                dets = b.subscribe(
                    b.key("perception/bricks"), BrickDetections, maxsize=16, policy=Policy.BLOCK
                )
                pose = b.publisher(b.key("uav_flight/tf"), FrameTransform)
                image = b.publisher(b.key("camera_down/image"), RawImage)
                depth_pub = b.publisher(b.key("camera_down/depth"), RawImage)
                left = b.publisher(b.key("camera_left/image"), RawImage)
                await asyncio.sleep(0.5)
                pose.put(
                    FrameTransform(
                        parent_frame_id="world",
                        child_frame_id="body",
                        translation=Vector3(x=1.0, y=2.0, z=3.0),
                        rotation=Quaternion(w=1.0),
                    )
                )
                depth_pub.put(_depth(depth, 0.0))
                await asyncio.sleep(0.3)
                got = []
                for k in range(3):
                    image.put(_raw(img, 0.1 * k))
                    got.append(await dets.recv(timeout=10.0))
                last = None
                while last is None or len(last.tracks) < 2:
                    last = await tracks.recv(timeout=10.0)
                image.put(_raw(np.zeros_like(img), 0.5))  # a black frame
                black = await dets.recv(timeout=10.0)
                left.put(_raw(img, 0.6))  # a camera without calibration
                uncal = await dets.recv(timeout=10.0)
                return got, last, (black, uncal)

    got, tracks, (black, uncal) = asyncio.run(main())
    assert [sorted(d.type for d in m.detections) for m in got] == [["B", "R"]] * 3
    assert all(d.in_world for m in got for d in m.detections)
    by_type = {t.type: t for t in tracks.tracks}
    assert set(by_type) == {"R", "B"}
    assert np.allclose(by_type["R"].position[:2], [1.3, 2.2], atol=0.05)
    assert np.allclose(by_type["B"].position[:2], [0.4, 1.7], atol=0.05)
    assert len(by_type["R"].covariance) == 16
    assert (black.skipped, black.detections) == ("black", [])
    assert (uncal.camera, uncal.skipped) == ("camera_left", "no_calibration")


def test_wall_from_a_side_camera_depth_through_the_service_glue() -> None:
    from runtime import Node
    from runtime.testing import loopback_config
    from services.sim.camera import Intrinsics, render_rgbd
    from services.sim.scenes import uav_wall_view

    scene, T_world_cam = uav_wall_view(2)
    _, depth = render_rgbd(scene, T_world_cam, Intrinsics(), 2)
    cfg = UavPerceptionConfig(
        cameras=[CameraEntry(name="camera_left")],
        geofence=scene.geofence.tolist(),
        down_camera="camera_left",
    )

    async def main():
        async with Node.open(loopback_config(), name="uav_perception") as node:
            svc = UavPerceptionService(node, cfg)
            assert svc.wall_once() is None  # no UAV pose yet: nothing to say
            mount = svc.models["camera_left"].T_body_cam
            T_then = T_world_cam @ np.linalg.inv(mount)
            # the frame was taken at t = 4; it arrives when the UAV is 3 m further on: the
            # wall is seen from where the camera was, not from where the UAV is now
            T_now = T_then.copy()
            T_now[:3, 3] += (3.0, 0.0, 0.0)
            svc.poses.extend([(4.0, T_then), (6.0, T_now)])
            svc.T_world_body = T_now
            svc.depth["camera_left"] = (4.0, depth)
            at_rest = svc.wall_once()
            # a frame taken at 2 m/s is left out: a pose stamped a little off moves the wall
            T_before = T_then.copy()
            T_before[:3, 3] -= (0.4, 0.0, 0.0)
            svc.poses.clear()
            svc.poses.extend([(3.8, T_before), (4.0, T_then), (6.0, T_now)])
            moving = svc.wall_once()
            assert not moving.found and moving.reasons.get("moving") == 1, moving.reasons
            return at_rest

    msg = asyncio.run(main())
    pts = np.array([scene.uav_wall_segments[0][0]] + [b for _, b in scene.uav_wall_segments])
    centre = pts.mean(axis=0)
    assert msg.found, msg.reasons
    assert np.hypot(msg.x - centre[0], msg.y - centre[1]) < 0.1
    assert {s.model_index for s in msg.segments} >= {1}


def test_a_late_frame_is_projected_from_the_pose_it_was_taken_at(synth) -> None:
    # The UAV flies on while a frame is rendered, sent and decoded: in the simulated mission
    # at 5x the frame arrives seconds of sim time late. Projected from the latest pose, the
    # brick would land under where the UAV is now (here 5 m further on), not where it lies.
    cfg = UavPerceptionConfig(cameras=[CameraEntry(name="camera_down")], image_schema="raw",
                              use_marker=False, wall_hz=0.5)  # fmt: skip
    T_then = np.eye(4)
    T_then[:3, 3] = (1.0, 2.0, 3.0)
    img = synth.render(
        [synth.SynthBrick(BrickType.RED, 1.3, 2.2, 0.4)],
        T_then @ camera_model(cfg.cameras[0]).T_body_cam,
    )
    depth = np.full(img.shape[:2], 2.8, np.float32)

    def tf(x: float, t: float) -> FrameTransform:
        return FrameTransform(timestamp=Time.from_seconds(t), parent_frame_id="world",
                              child_frame_id="body", translation=Vector3(x=x, y=2.0, z=3.0),
                              rotation=Quaternion(w=1.0))  # fmt: skip

    async def main() -> BrickDetections:
        async with node_pair() as (a, b):
            async with running(UavPerceptionService, cfg, a):
                dets = b.subscribe(b.key("perception/bricks"), BrickDetections, maxsize=4)
                pose = b.publisher(b.key("uav_flight/tf"), FrameTransform)
                image = b.publisher(b.key("camera_down/image"), RawImage)
                depth_pub = b.publisher(b.key("camera_down/depth"), RawImage)
                await asyncio.sleep(0.5)
                for k in range(6):  # 1 m/s along x from t = 10 s, the frame taken at 11 s
                    pose.put(tf(0.0 + k, 10.0 + k))
                    await asyncio.sleep(0.05)
                depth_pub.put(_depth(depth, 15.0))
                await asyncio.sleep(0.3)
                image.put(_raw(img, 11.0))
                return await dets.recv(timeout=10.0)

    got = asyncio.run(main())
    assert [d.type for d in got.detections] == ["R"]
    assert np.allclose(got.detections[0].position[:2], [1.3, 2.2], atol=0.05)


def test_the_body_pose_at_a_stamp_interpolates_and_clamps() -> None:
    from services.uav_perception.service import body_pose_at

    def T(x: float) -> np.ndarray:
        M = np.eye(4)
        M[0, 3] = x
        return M

    hist = [(1.0, T(0.0)), (2.0, T(2.0)), (3.0, T(4.0))]
    assert body_pose_at([], 1.0) is None
    assert body_pose_at(hist, 1.5)[0, 3] == pytest.approx(1.0)
    assert body_pose_at(hist, 2.75)[0, 3] == pytest.approx(3.5)
    assert body_pose_at(hist, 0.5)[0, 3] == 0.0  # before the history: the oldest
    assert body_pose_at(hist, 9.0)[0, 3] == 4.0  # after it: the latest
    assert body_pose_at(hist, 0.0)[0, 3] == 4.0  # no stamp: the latest


def test_the_published_wall_pose_is_the_mean_of_the_accepted_estimates() -> None:
    from services.uav_perception.service import mean_pose

    # the yaw is averaged on the circle: either side of +-pi is pi, not 0
    x, y, yaw = mean_pose([(1.0, 2.0, np.pi - 0.1), (3.0, 4.0, -np.pi + 0.1)])
    assert (x, y) == (2.0, 3.0) and abs(abs(yaw) - np.pi) < 1e-9
    x, y, yaw = mean_pose([(8.43, 12.3, -0.13), (8.57, 12.42, -0.15), (8.44, 12.33, -0.14)])
    assert yaw == pytest.approx(-0.14) and x == pytest.approx(8.48)
