"""The simulated VLP-16: geometry through the packet encoding, noise, dropouts, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.geometry import pose
from services.sim.world import Box, Scene

pytestmark = pytest.mark.timeout(60)

lidar = pytest.importorskip("services.sim.lidar")
packets_mod = pytest.importorskip("services.sim.vlp16_packets")


def wall_scene(distance: float, z: float = 0.0) -> Scene:
    """A large wall whose near face is `distance` m in front of (0, 0, z) along +x."""
    box = Box("w", "uav_wall", pose(distance + 0.5, 0.0, z), np.array([1.0, 60.0, 60.0]))
    return Scene(bricks=[], geofence=np.zeros((0, 2)), boxes=[box])


def wall_points(cloud: np.ndarray, distance: float) -> np.ndarray:
    """Points on the wall's face: within 30 deg of forward and well away from the ground."""
    az = np.degrees(np.arctan2(cloud[:, 1], cloud[:, 0]))
    return cloud[(np.abs(az) < 30) & (np.abs(cloud[:, 0] - distance) < 0.5)]


def test_plane_at_known_distance_decodes_at_that_distance_with_velodyne_decoder():
    vd = pytest.importorskip("velodyne_decoder")
    sim = lidar.Vlp16Sim(wall_scene(6.0, z=40.0), noise_sigma=0.03, seed=3)
    pk = sim.packets(pose(0.0, 0.0, 40.0))  # high up: the ground is out of range of interest
    decoder = vd.StreamDecoder(vd.Config(model=vd.Model.VLP16))
    clouds = []
    # A decoder emits a revolution when the azimuth wraps, so feed two revolutions.
    for i, p in enumerate(pk + pk):
        out = decoder.decode(i * 1.327e-3, p)
        if out is not None:
            clouds.append(out[1])
    cloud = np.vstack(clouds)
    on = wall_points(cloud, 6.0)
    assert len(on) > 2000
    assert abs(float(np.mean(on[:, 0])) - 6.0) < 0.005
    assert 0.02 < float(np.std(on[:, 0])) < 0.04  # the configured 3 cm sigma
    assert set(np.unique(cloud[:, 6]).astype(int)) == set(range(16))


def test_points_and_packets_of_one_revolution_agree_with_the_reference_decoder():
    sim = lidar.Vlp16Sim(wall_scene(4.0), noise_sigma=0.0, seed=1)
    pts, pk = sim.revolution(pose(0.0, 0.0, 2.0))
    dec = packets_mod.decode(pk)
    assert dec.shape == pts.shape
    np.testing.assert_allclose(np.sort(dec, axis=0), np.sort(pts, axis=0), atol=1e-4)
    on = wall_points(pts, 4.0)
    assert np.all(np.abs(on[:, 0] - 4.0) < 0.002)  # 2 mm quantisation, no noise


def test_packets_have_the_vlp16_layout():
    sim = lidar.Vlp16Sim(wall_scene(5.0), seed=0)
    pk = sim.packets(pose(0.0, 0.0, 1.5), t0_us=1_000_000)
    assert len(pk) == 75 and all(len(p) == 1206 for p in pk)
    raw = np.frombuffer(pk[1], packets_mod.PACKET_DTYPE)[0]
    assert np.all(raw["blocks"]["flag"] == 0xEEFF)
    assert raw["mode"] == 0x37 and raw["product"] == 0x22
    assert raw["timestamp"] == 1_000_000 + round(24 * 55.296)
    az = np.frombuffer(b"".join(pk), packets_mod.PACKET_DTYPE)["blocks"]["azimuth"].ravel()
    assert az[0] == 0 and np.all(np.diff(az.astype(int)) == 40)  # 0.4 deg per block


def test_same_seed_gives_the_same_scan_and_another_seed_another_noise():
    from services.sim import scenes

    scene = scenes.ugv_pile_scene(5)
    T = scenes.ugv_scan_pose(scene)
    a = lidar.Vlp16Sim(scene, seed=11).packets(T)
    b = lidar.Vlp16Sim(scene, seed=11).packets(T)
    c = lidar.Vlp16Sim(scene, seed=12).packets(T)
    assert a == b
    assert a != c


def test_pile_scan_sees_the_pile_and_the_patches_are_brighter():
    from services.sim import scenes
    from services.sim.geometry import inv

    scene = scenes.ugv_pile_scene(2)
    T = scenes.ugv_scan_pose(scene)
    pts = lidar.Vlp16Sim(scene, noise_sigma=0.0, seed=0).points(T)
    world = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
    local = (inv(scene.ugv_pile_pose) @ np.column_stack([world, np.ones(len(world))]).T).T
    tops = (
        (np.abs(local[:, 2] - 0.2) < 0.01)
        & (np.abs(local[:, 0]) < 3.5)
        & (np.abs(local[:, 1]) < 2.5)
    )
    assert tops.sum() > 300  # many returns on brick tops
    # Patches are 0.16 m squares at brick centres: their returns are the brightest.
    near_patch = np.zeros(len(pts), bool)
    for b in scene.bricks:
        if b.id.startswith("ugv-"):
            p = (inv(b.pose) @ np.column_stack([world, np.ones(len(world))]).T).T
            near_patch |= (
                (np.abs(p[:, 0]) < 0.07) & (np.abs(p[:, 1]) < 0.07) & (np.abs(p[:, 2] - 0.1) < 0.01)
            )
    assert near_patch.sum() > 10
    assert np.median(pts[near_patch, 3]) > 2 * np.median(pts[tops & ~near_patch, 3])


def test_grazing_incidence_drops_returns_and_max_range_cuts_far_ones():
    sim = lidar.Vlp16Sim(Scene(bricks=[], geofence=np.zeros((0, 2))), noise_sigma=0.0, seed=0)
    pts = sim.points(pose(0.0, 0.0, 1.0))
    r = np.linalg.norm(pts[:, :3], axis=1)
    # Ground hits: the -1 deg ring meets the ground at 57 m with cos(incidence) = 0.017 (never),
    # the -15 deg ring at 3.7 m head on (always).
    ring0 = pts[:, 4] == 0
    assert ring0.sum() > 1700
    assert not np.any(pts[:, 4] == 7)
    short = lidar.Vlp16Sim(Scene(bricks=[], geofence=np.zeros((0, 2))), max_range=3.0, seed=0)
    assert len(short.points(pose(0.0, 0.0, 1.0))) == 0
    assert r.max() < 100.0
