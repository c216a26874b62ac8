"""The simulated actuators over real Zenoh on loopback, on a compressed sim clock: a scripted
pick-and-place through the real services' interfaces only, checked against the world's truth.

The UGV drives to the pile, lowers the gripper onto a brick until the contact switch closes,
grips, lifts, swings round to the storage and releases: the world says the brick is stored.
The UAV takes off, flies over a brick of its pile, descends through the cone onto it, grips,
flies to the W wall and releases: the world says the brick is placed. Bad requests come back
with the error kinds the real services' own checks raise.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.ur.errors import ProtectiveStop, Unreachable, UrError
from runtime import ConfigError, Message, Node, RemoteError, RpcTimeout, load_config
from runtime.service import build_services
from runtime.testing import free_tcp_endpoint, loopback_config, running
from services.sim import messages as m
from services.sim.actuators.arm import SimArmConfig, SimArmService
from services.sim.actuators.base import SimBaseConfig, SimBaseService
from services.sim.actuators.flight import SimFlightConfig, SimFlightService
from services.sim.actuators.hosted import OnRobot
from services.sim.actuators.storage import SimStorageConfig, SimStorageService
from services.sim.geometry import inv, pose
from services.sim.service import WorldService, WorldServiceConfig
from services.uav_flight import messages as fm
from services.uav_flight.safety import SetpointRefused
from services.ugv_arm.messages import (
    ArmState,
    Grip,
    GripperState,
    MoveJ,
    MoveL,
    MoveResult,
    Recover,
    Release,
    Stop,
)
from services.ugv_base.messages import BaseState, DriveTo, Empty
from services.ugv_storage.messages import Empty as StorageEmpty
from services.ugv_storage.messages import MoveCompartment, StorageState

pytestmark = pytest.mark.timeout(60)

HOST = "127.0.0.87"  # sim allotment 127.0.0.80-89
SEED = 0
RATE = 5.0  # sim seconds per wall second
MOUNT = [0.35, 0.0, 0.55, 0.0]  # the world's default ugv_arm_mount
DOWN = [math.pi, 0.0, 0.0]  # tool z pointing down
UGV = "bw/ugv"
UAV = "bw/uav/uav_flight/rpc"
# The arena's geofence ([-19, 19] x [-24, 24] m) as north/east around the UAV's start (14, -8).
FENCE = [[-16.0, -33.0], [-16.0, 5.0], [32.0, 5.0], [32.0, -33.0]]


@contextlib.asynccontextmanager
async def sim(*, flight: bool = False, ugv: bool = False) -> AsyncIterator[tuple[Node, Node]]:
    """The world and the sim actuators on one sim-clock node; a client node connected to it."""
    ep = free_tcp_endpoint(HOST)
    cfg = loopback_config(listen=[ep], robot="ugv", clock="sim")
    async with Node.open(cfg, name="sim") as a, Node.open(loopback_config(connect=[ep]), "t") as b:
        async with contextlib.AsyncExitStack() as stack:
            world = WorldServiceConfig(seed=SEED, rate=RATE, step=0.02, truth_period=0.1)
            await stack.enter_async_context(running(WorldService, world, a))
            if ugv:
                base = SimBaseConfig(
                    max_speed=2.0, max_accel=1.5, max_yaw_rate=1.5, max_yaw_accel=2.0
                )
                await stack.enter_async_context(running(SimBaseService, base, a))
                await stack.enter_async_context(running(SimArmService, SimArmConfig(), a))
                await stack.enter_async_context(
                    running(SimStorageService, SimStorageConfig(speed=0.3), a)
                )
            if flight:
                fc = SimFlightConfig(
                    geofence=FENCE, altitude_floor=0.1, altitude_ceiling=8.0, vel_xy=4.0
                )
                await stack.enter_async_context(running(SimFlightService, fc, a))
            yield a, b


async def call(node: Node, key: str, req: Message, resp: type, timeout: float = 20.0) -> Any:
    """An RPC that waits for the queryable to reach the client's session first."""
    for _ in range(50):
        try:
            return await node.call(key, req, resp, timeout=timeout)
        except RpcTimeout as e:
            if "no service answered" not in str(e):
                raise
            await asyncio.sleep(0.1)
    return await node.call(key, req, resp, timeout=timeout)


async def truth(node: Node) -> m.WorldTruth:
    return await call(node, "bw/sim/world/rpc/truth", m.ScoreRequest(), m.WorldTruth)


def brick(t: m.WorldTruth, brick_id: str) -> m.BrickTruth:
    return next(b for b in t.bricks if b.id == brick_id)


def robot(t: m.WorldTruth, name: str) -> np.ndarray:
    return m.from_pose(next(r.pose for r in t.robots if r.name == name))


def holding(t: m.WorldTruth, holder: str) -> str:
    return next(h.brick for h in t.holders if h.name == holder)


async def fresh(sub: Any, t: m.WorldTruth) -> fm.FlightState:
    """The first flight state stamped after the truth `t` (older ones may still be queued)."""
    while True:
        s = await sub.recv(timeout=5.0)
        if s.stamp.to_seconds() > t.timestamp.to_seconds():
            return s


def floats(*xs: float) -> list[float]:
    return [float(x) for x in xs]


async def kind_of(coro: Any) -> str:
    with pytest.raises(RemoteError) as e:
        await coro
    return e.value.kind


def test_ugv_picks_a_pile_brick_into_storage_through_the_real_interfaces() -> None:
    async def go() -> None:
        async with sim(ugv=True) as (_, b):
            t0 = await truth(b)
            start = robot(t0, "ugv")[:2, 3]
            pile = [x for x in t0.bricks if x.id.startswith("ugv-R") and x.status == "pile"]
            target = min(
                pile, key=lambda x: math.dist(start, (x.pose.position.x, x.pose.position.y))
            )
            bp = np.array([target.pose.position.x, target.pose.position.y])
            # Stand 1.1 m short of the brick, facing it: the arm base (0.35 m ahead) is 0.75 m off.
            away = (start - bp) / np.linalg.norm(start - bp)
            stand = bp + 1.1 * away
            yaw = math.atan2(-away[1], -away[0])

            st = await call(
                b, f"{UGV}/base/rpc/drive_to", DriveTo(pose=floats(*stand, yaw)), BaseState
            )
            assert st.status == "arrived" and math.dist(st.pose[:2], stand) < 0.03
            t1 = await truth(b)
            assert np.linalg.norm(robot(t1, "ugv")[:2, 3] - stand) < 0.03  # the world followed

            # The brick in the arm base frame, from the ground truth.
            T_ab = robot(t1, "ugv") @ pose(*MOUNT)
            p = inv(T_ab) @ np.array([*bp, target.pose.position.z, 1.0])
            top = p[2] + 0.1
            above = floats(p[0], p[1], top + 0.15, *DOWN)
            r = await call(b, f"{UGV}/arm/rpc/move_l", MoveL(pose=above, speed=0.5), MoveResult)
            assert not r.contact and np.allclose(r.tcp_pose[:3], above[:3], atol=1e-3)
            assert r.duration > 0.5  # motion takes sim time
            # Into the brick without until_contact: the UR halts in a protective stop, as on a
            # collision; moves are refused until recover.
            push = MoveL(pose=floats(p[0], p[1], top - 0.03, *DOWN), speed=0.1)
            assert await kind_of(b.call(f"{UGV}/arm/rpc/move_l", push, MoveResult)) == (
                ProtectiveStop.__name__
            )
            assert await kind_of(b.call(f"{UGV}/arm/rpc/move_l", push, MoveResult)) == (
                ProtectiveStop.__name__
            )
            st = await call(b, f"{UGV}/arm/rpc/recover", Recover(), ArmState)
            assert not st.protective_stop and st.tcp_pose[2] == pytest.approx(top, abs=2e-3)
            await call(b, f"{UGV}/arm/rpc/move_l", MoveL(pose=above, speed=0.5), MoveResult)
            down = MoveL(pose=floats(p[0], p[1], top - 0.03, *DOWN), speed=0.1, until_contact=True)
            r = await call(b, f"{UGV}/arm/rpc/move_l", down, MoveResult)
            assert r.contact and r.tcp_pose[2] == pytest.approx(top, abs=2e-3)  # stopped on it
            g = await call(b, f"{UGV}/gripper/rpc/grip", Grip(), GripperState)
            assert g.magnets and g.contact
            t2 = await truth(b)
            assert holding(t2, "ugv_gripper") == target.id
            assert brick(t2, target.id).status == "held"

            up = floats(p[0], p[1], top + 0.3, *DOWN)
            await call(b, f"{UGV}/arm/rpc/move_l", MoveL(pose=up, speed=0.5), MoveResult)
            lifted = brick(await truth(b), target.id).pose.position.z
            assert lifted == pytest.approx(target.pose.position.z + 0.3, abs=0.01)
            # Swing round over compartment 0's bin in reach: a joint-space move to a TCP pose
            # behind the arm (the straight TCP line there passes the base column).
            bin_ab = inv(pose(*MOUNT)) @ np.array([-0.4, -0.3, 0.25 + 0.2 + 0.03, 1.0])
            high = floats(bin_ab[0], bin_ab[1], bin_ab[2] + 0.5, *DOWN)
            with pytest.raises(RemoteError, match="no joint solution on the line"):
                await call(b, f"{UGV}/arm/rpc/move_l", MoveL(pose=high, speed=0.5), MoveResult)
            r = await call(b, f"{UGV}/arm/rpc/move_j", MoveJ(pose=high, speed=2.0), MoveResult)
            assert r.tcp_pose[:3] == pytest.approx(high[:3], abs=1e-3)
            arm = b.subscribe(f"{UGV}/arm/state", ArmState, maxsize=1)
            assert (await arm.recv(timeout=5.0)).tcp_pose[:3] == pytest.approx(high[:3], abs=1e-3)
            s = await call(
                b, f"{UGV}/storage/rpc/move_compartment", MoveCompartment(compartment=0, bin=2),
                StorageState,
            )  # fmt: skip
            assert s.positions[0] == 2
            over = floats(bin_ab[0], bin_ab[1], bin_ab[2], *DOWN)
            await call(b, f"{UGV}/arm/rpc/move_l", MoveL(pose=over, speed=0.5), MoveResult)
            g = await call(b, f"{UGV}/gripper/rpc/release", Release(), GripperState)
            assert not g.magnets
            t3 = await truth(b)
            stored = brick(t3, target.id)
            assert stored.status == "stored" and holding(t3, "ugv_gripper") == ""
            in_base = inv(robot(t3, "ugv")) @ m.from_pose(stored.pose)
            assert in_base[:3, 3] == pytest.approx([-0.4, -0.3, 0.25 + 0.1], abs=0.01)

            # The bin rides with the base: drive on, the brick stays in the bin.
            here = robot(t3, "ugv")
            goal = here @ pose(1.0, 0.0)
            goal_xyyaw = floats(goal[0, 3], goal[1, 3], math.atan2(goal[1, 0], goal[0, 0]))
            await call(b, f"{UGV}/base/rpc/drive_to", DriveTo(pose=goal_xyyaw), BaseState)
            t4 = await truth(b)
            in_base = inv(robot(t4, "ugv")) @ m.from_pose(brick(t4, target.id).pose)
            assert in_base[:3, 3] == pytest.approx([-0.4, -0.3, 0.35], abs=0.02)

            # The compartment's belt takes its time: 0.41 m at 0.3 m/s.
            t_before = (await truth(b)).timestamp.to_seconds()
            s = await call(
                b, f"{UGV}/storage/rpc/move_compartment", MoveCompartment(compartment=0, bin=0),
                StorageState,
            )  # fmt: skip
            took = (await truth(b)).timestamp.to_seconds() - t_before
            assert s.positions == [0, 2, 2] and took >= 0.41 / 0.3 - 0.05

    asyncio.run(go())


def uav_slot(slot_prefix: str = "uav-") -> tuple[str, np.ndarray]:
    """A first-layer slot of the UAV wall, from the same scene the world builds."""
    from services.sim.service import build_world

    scene = build_world(WorldServiceConfig(seed=SEED)).scene
    slots = [(i, T) for i, _, T in scene.slots if i.startswith(slot_prefix)]
    i, T = min(slots, key=lambda s: s[1][2, 3] + 0.01 * abs(s[1][0, 3] - 7.0))
    return i, T


def test_uav_grasps_a_pile_brick_and_places_it_on_the_wall() -> None:
    async def go() -> None:
        async with sim(flight=True) as (_, b):
            state = b.subscribe("bw/uav/uav_flight/state", fm.FlightState, maxsize=1)
            t0 = await truth(b)
            home = robot(t0, "uav")[:2, 3]

            def ne(x: float, y: float) -> tuple[float, float]:
                return float(y - home[1]), float(x - home[0])

            r = await call(b, f"{UAV}/takeoff", fm.Takeoff(altitude=2.0), fm.FlightResult)
            assert r.ok and r.altitude == pytest.approx(2.0, abs=0.15)
            body = robot(await truth(b), "uav")
            assert body[2, 3] == pytest.approx(2.0 + 0.4, abs=0.2)  # the world has it up

            pile = [x for x in t0.bricks if x.id.startswith("uav-R") and x.status == "pile"]
            target = min(
                pile, key=lambda x: math.dist(home, (x.pose.position.x, x.pose.position.y))
            )
            n, e = ne(target.pose.position.x, target.pose.position.y)
            top = target.pose.position.z + 0.1
            await call(b, f"{UAV}/goto", fm.Goto(north=n, east=e, altitude=1.2), fm.FlightResult)
            # As the UAV machine grasps: magnet on above the brick, then down through the cone
            # to 5 cm below the top face (UavMissionConfig.grasp_press): the plate stops on the
            # face and rides up its compliant rods, so the descent ends there and the energised
            # magnet takes the brick when the plate meets it.
            await call(b, f"{UAV}/grip", fm.Grip(on=True), fm.FlightResult)
            assert holding(await truth(b), "uav_gripper") == ""  # nothing within reach up here
            press = top - 0.05
            r = await call(
                b, f"{UAV}/descend_to", fm.DescendTo(north=n, east=e, altitude=press),
                fm.FlightResult,
            )  # fmt: skip
            assert r.altitude == pytest.approx(press, abs=0.03)
            t1 = await truth(b)
            assert holding(t1, "uav_gripper") == target.id
            s = await fresh(state, t1)
            assert s.magnet and s.grasp_switch and s.armed and s.offboard

            slot, T_slot = uav_slot()
            sn, se = ne(T_slot[0, 3], T_slot[1, 3])
            place = float(T_slot[2, 3]) + 0.1  # plate on the placed brick's top face
            await call(b, f"{UAV}/goto", fm.Goto(north=n, east=e, altitude=2.6), fm.FlightResult)
            lifted = brick(await truth(b), target.id).pose.position.z
            assert lifted == pytest.approx(2.6 - 0.1, abs=0.1)  # the brick came along
            await call(b, f"{UAV}/goto", fm.Goto(north=sn, east=se, altitude=2.6), fm.FlightResult)
            await call(
                b, f"{UAV}/descend_to", fm.DescendTo(north=sn, east=se, altitude=place),
                fm.FlightResult,
            )  # fmt: skip
            await call(b, f"{UAV}/grip", fm.Grip(on=False), fm.FlightResult)
            t2 = await truth(b)
            placed = brick(t2, target.id)
            assert placed.status == "placed", (slot, placed)
            assert math.dist((placed.pose.position.x, placed.pose.position.y), T_slot[:2, 3]) < 0.1
            assert placed.pose.position.z == pytest.approx(T_slot[2, 3], abs=0.01)
            s = await fresh(state, t2)
            assert not s.grasp_switch and 90.0 < s.battery_percent < 100.0  # it drains

            # The fence, as the real service keeps it: refused before anything moves.
            far = fm.Goto(north=0.0, east=20.0, altitude=2.0)  # 20 m east of home: outside
            assert await kind_of(b.call(f"{UAV}/goto", far, fm.FlightResult)) == (
                SetpointRefused.__name__
            )
            high = fm.Goto(north=sn, east=se, altitude=9.0)
            assert await kind_of(b.call(f"{UAV}/goto", high, fm.FlightResult)) == (
                SetpointRefused.__name__
            )
            low = fm.DescendTo(north=sn, east=se, altitude=0.05)
            assert await kind_of(b.call(f"{UAV}/descend_to", low, fm.FlightResult)) == (
                SetpointRefused.__name__
            )
            safety = b.subscribe("bw/uav/uav_flight/safety", fm.SafetyStats, maxsize=1)
            stats = await safety.recv(timeout=5.0)
            assert stats.refused_by_reason == {
                "outside polygon": 1, "above ceiling": 1, "below floor": 1
            }  # fmt: skip
            here = robot(await truth(b), "uav")
            assert math.dist(here[:2, 3], T_slot[:2, 3]) < 0.2  # and it stayed where it was

            r = await call(b, f"{UAV}/land", fm.Empty(), fm.FlightResult)
            assert r.flight_mode == "LAND"

    asyncio.run(go())


def test_bad_requests_get_the_real_services_error_kinds() -> None:
    async def go() -> None:
        async with sim(ugv=True, flight=True) as (_, b):
            arm, base = f"{UGV}/arm/rpc", f"{UGV}/base/rpc"
            cases = [
                (f"{arm}/move_l", MoveL(pose=[0.6, 0.0, 0.3, *DOWN], speed=0.0), "ValueError"),
                (f"{arm}/move_l", MoveL(pose=[0.6, 0.0, 0.3]), "ValueError"),
                (f"{arm}/move_l", MoveL(pose=[2.5, 0.0, 0.3, *DOWN]), Unreachable.__name__),
                (f"{arm}/move_l", MoveL(pose=[0.6, 0.0, -0.6, *DOWN]), Unreachable.__name__),
                (f"{arm}/move_j", MoveJ(q=[0.0, 0.0, 0.0, 0.0, 0.0, 7.0]), Unreachable.__name__),
                (f"{arm}/move_j", MoveJ(q=[0.0] * 6, speed=9.0), "ValueError"),
                (f"{arm}/move_j", MoveJ(), "ValueError"),  # neither joints nor a pose
                (f"{arm}/move_j", MoveJ(pose=[2.5, 0.0, 0.3, *DOWN]), Unreachable.__name__),
                (f"{arm}/stop", Stop(decel=-1.0), "ValueError"),
                (f"{UGV}/gripper/rpc/grip", Grip(), UrError.__name__),  # nothing at the plate
                (f"{base}/drive_to", DriveTo(pose=[1.0, float("nan"), 0.0]), "ValueError"),
                (f"{base}/drive_to", DriveTo(pose=[100.0, 0.0, 0.0]), "ValueError"),
                (f"{base}/drive_to", DriveTo(pose=[-14.0, -8.0, 0.0], max_speed=9.0), "ValueError"),
                (
                    f"{UGV}/storage/rpc/move_compartment",
                    MoveCompartment(compartment=3, bin=0),
                    "ValueError",
                ),
                (
                    f"{UGV}/storage/rpc/move_compartment",
                    MoveCompartment(compartment=0, bin=5),
                    "ValueError",
                ),
                (f"{UAV}/goto", fm.Goto(north=1.0, east=1.0, altitude=2.0), "BrickworkError"),
                (f"{UAV}/takeoff", fm.Takeoff(altitude=9.0), SetpointRefused.__name__),
                (f"{UAV}/disarm", fm.Empty(), None),  # on the ground: allowed
            ]
            await call(b, f"{UGV}/storage/rpc/state", StorageEmpty(), StorageState)
            await call(b, f"{base}/state", Empty(), BaseState)
            await call(b, f"{arm}/recover", Recover(), ArmState)
            for key, req, kind in cases:
                if kind is None:
                    await call(b, key, req, fm.FlightResult)
                    continue
                got = await kind_of(call(b, key, req, MoveResult))
                assert got == kind, (key, req)
            g = await call(b, f"{UGV}/gripper/rpc/release", Release(), GripperState)
            assert not g.magnets  # the failed grip switched them off again

    asyncio.run(go())


MISSION = Path(__file__).resolve().parents[2] / "configs" / "sim" / "mission.toml"


def test_the_mission_config_builds_every_service_under_its_robot() -> None:
    config = load_config(MISSION)
    fields = {n: e.fields for n, e in config.services.items()}
    # Values the world and the actuators must agree on, written twice in the file.
    assert fields["world"]["ugv_arm_mount"] == fields["sim_arm"]["mount"]
    assert fields["world"]["uav_gripper_offset"] == fields["sim_flight"]["gripper_offset"]

    async def go() -> None:
        async with Node.open(loopback_config(listen=[free_tcp_endpoint(HOST)]), "t") as node:
            services = {s.name: s for s in build_services(node, config, list(config.services))}
            robots = {n: s.inner.node.robot if isinstance(s, OnRobot) else s.node.robot
                      for n, s in services.items()}  # fmt: skip
            assert robots == {
                "world": "ugv", "base": "ugv", "arm": "ugv", "storage": "ugv", "lidar": "ugv",
                "perception": "ugv", "planning": "ugv",
                "uav_flight": "uav", "uav_perception": "uav", "tracker": "uav",
            }  # fmt: skip
            assert services["uav_flight"].node.key("uav_flight", "state") == (
                "bw/uav/uav_flight/state"
            )

    asyncio.run(go())


def test_on_robot_needs_a_robot_and_a_known_service() -> None:
    async def go() -> None:
        async with Node.open(loopback_config(listen=[free_tcp_endpoint(HOST)]), "t") as node:
            with pytest.raises(ConfigError, match="needs a robot"):
                OnRobot(node, {"service": "tracker"})
            with pytest.raises(ConfigError, match="no service 'nope'"):
                OnRobot(node, {"service": "nope", "robot": "uav"})
            with pytest.raises(ConfigError, match="services.tracker.gate"):
                OnRobot(node, {"service": "tracker", "robot": "uav", "gate": "wide"})

    asyncio.run(go())


def test_the_uav_plate_rides_up_its_rods_on_a_face_and_closes_the_switch_at_press() -> None:
    from services.sim.actuators.contact import plate_lift

    # over a brick's top face at 0.2 m (travel 0.12): the plate is pushed up once below it
    assert plate_lift(0.2, 0.5, 0.12) == 0.0
    assert plate_lift(0.2, 0.15, 0.12) == pytest.approx(0.05)
    assert plate_lift(0.2, 0.0, 0.12) == pytest.approx(0.12)  # the rods bottom out
    assert plate_lift(None, 0.0, 0.12) == 0.0  # open ground: nothing to press
