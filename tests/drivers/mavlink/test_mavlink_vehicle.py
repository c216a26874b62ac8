"""The point-mass multicopter and the gripper, stepped by hand (pure, no network)."""

import math

import numpy as np
import pytest

from drivers.mavlink.gripper import Gripper, Patch
from drivers.mavlink.vehicle import Limits, Multicopter, WindModel

pytestmark = pytest.mark.timeout(20)
DT = 0.005


def fly(uav: Multicopter, seconds: float) -> list[np.ndarray]:
    track = []
    for _ in range(int(seconds / DT)):
        uav.step(DT)
        track.append(uav.p.copy())
    return track


def airborne(**kw) -> Multicopter:
    uav = Multicopter(**kw)
    uav.armed = True
    uav.p[:] = (0.0, 0.0, -2.5)
    uav.hold_here()
    return uav


def test_position_step_settles_within_5cm_and_respects_velocity_and_accel_limits():
    uav = airborne()
    uav.set_target(4.0, 3.0, -2.5)
    vmax = amax = 0.0
    for _ in range(int(6.0 / DT)):
        uav.step(DT)
        vmax = max(vmax, math.hypot(uav.v[0], uav.v[1]))
        amax = max(amax, math.hypot(uav.a[0], uav.a[1]))
    assert np.linalg.norm(uav.p - (4.0, 3.0, -2.5)) < 0.05
    assert vmax <= 1.05 * Limits().vel_xy  # the limit is on the commanded velocity
    assert amax <= Limits().acc + 1e-6


def test_climb_rate_is_limited():
    uav = Multicopter()
    uav.armed = True
    uav.set_target(0.0, 0.0, -10.0)
    track = fly(uav, 2.0)
    climb = max((a[2] - b[2]) / DT for a, b in zip(track, track[1:], strict=False))
    assert climb <= 1.05 * Limits().vel_up


def test_wind_burst_is_rejected_and_steady_wind_leaves_no_offset():
    uav = airborne()
    uav.wind.burst((3.0, 0.0, 0.0), 1.0)
    track = fly(uav, 1.0)
    peak = max(abs(p[0]) for p in track)
    assert peak > 0.05  # the burst really pushed it
    fly(uav, 4.0)
    assert np.linalg.norm(uav.p - (0.0, 0.0, -2.5)) < 0.05
    uav.wind.burst((0.0, 1.0, 0.0), 60.0)  # a minute of steady wind
    fly(uav, 20.0)
    assert abs(uav.p[1]) < 0.05  # the integral term took it


def test_gusts_are_reproducible_from_the_seed_and_differ_between_seeds():
    a = [WindModel(seed=7, sigma=1.0).step(0.01) for _ in range(3)]
    w1, w2, w3 = (
        WindModel(seed=7, sigma=1.0),
        WindModel(seed=7, sigma=1.0),
        WindModel(seed=8, sigma=1.0),
    )
    s1 = np.array([w1.step(0.01) for _ in range(200)])
    s2 = np.array([w2.step(0.01) for _ in range(200)])
    s3 = np.array([w3.step(0.01) for _ in range(200)])
    assert len(a) == 3
    assert np.array_equal(s1, s2)
    assert not np.allclose(s1, s3)


def test_battery_drains_only_while_armed_and_faster_with_payload():
    idle, flying, loaded = Multicopter(), airborne(), airborne()
    loaded.payload_kg = 1.5
    for uav in (idle, flying, loaded):
        fly(uav, 10.0)
    assert idle.battery.fraction == 1.0
    assert 1.0 > flying.battery.fraction > loaded.battery.fraction
    assert flying.battery.voltage < idle.battery.voltage


def test_landing_stops_on_the_ground_and_stays_there_in_wind():
    uav = airborne()
    uav.descend()
    fly(uav, 6.0)
    assert uav.on_ground and uav.altitude == pytest.approx(0.0, abs=1e-6)
    uav.wind.burst((2.0, 0.0, 0.0), 2.0)
    fly(uav, 2.0)
    assert abs(uav.p[0]) < 1e-6


def test_grasp_switch_closes_only_when_pressed_on_a_patch_and_magnet_grasps():
    g = Gripper(patches=[Patch(brick_id=3, north=1.0, east=0.0, top=0.2)])
    assert g.update(1.0, 0.0, 0.5) is None and not g.switch  # above it
    assert g.update(1.5, 0.0, 0.1) is None and not g.switch  # beside it, on the ground
    assert g.floor(1.0, 0.0) == pytest.approx(0.2 - g.travel)
    g.update(1.0, 0.05, 0.19)
    assert not g.switch  # touching, not pressed yet
    g.update(1.0, 0.05, 0.17)
    assert g.switch
    g.magnet = True
    assert g.update(1.0, 0.05, 0.17) == "grasped" and g.held is not None and g.held.brick_id == 3
    assert g.update(3.0, 3.0, 2.0) is None and g.switch  # the load keeps it closed
    g.magnet = False
    assert g.update(3.0, 3.0, 0.2) == "released" and not g.switch
    assert g.patches[-1].north == 3.0
