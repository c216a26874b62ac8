"""The base service over Zenoh: drive_to through swerve control of the emulated steering servos."""

from __future__ import annotations

import asyncio
import math
from typing import TypeVar

import pytest

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.emulator import UGV_SERVOS, EmulatedBus
from runtime import Message, Node, Policy, RemoteError, RpcTimeout
from runtime.testing import node_pair, running
from services.ugv_base.messages import BaseState, DriveTo, Empty
from services.ugv_base.service import BaseConfig, BaseService

M = TypeVar("M", bound=Message)

pytestmark = pytest.mark.timeout(60)

DRIVE = "bw/ugv/base/rpc/drive_to"


async def until_served(
    node: Node, key: str, req: Message, resp: type[M], timeout: float = 10.0
) -> M:
    """Call `key` until it answers: a queryable declared in setup() takes a moment to reach
    the other session, and a query that finds no queryable ends at once with RpcTimeout."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while True:
        try:
            return await node.call(key, req, resp, timeout=1.0)
        except RpcTimeout:
            if loop.time() > end:
                raise
            await asyncio.sleep(0.05)


FAST = dict(
    max_speed=1.5, max_accel=2.0, max_yaw_rate=1.5, max_yaw_accel=3.0, steering_velocity_limit=6.0
)


def test_drive_to_arrives_at_the_goal_and_the_state_topic_follows() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS) as bus:
            async with node_pair(host="127.0.0.32") as (a, b):
                async with running(BaseService, BaseConfig(port=bus.path, **FAST), a):
                    await until_served(b, "bw/ugv/base/rpc/state", Empty(), BaseState)
                    sub = b.subscribe(
                        "bw/ugv/base/state", BaseState, maxsize=1, policy=Policy.KEEP_LATEST
                    )
                    st = await b.call(DRIVE, DriveTo(pose=[1.0, -0.6, 0.4]), BaseState, timeout=20)
                    assert st.status == "arrived"
                    assert math.hypot(st.pose[0] - 1.0, st.pose[1] + 0.6) < 0.02
                    assert st.pose[2] == pytest.approx(0.4, abs=0.02)
                    await asyncio.sleep(0.3)  # a state published after arrival
                    seen = await sub.recv(timeout=2)
                    assert len(seen.steering) == 4
                    # The servos on the bus really turned: the drive was sideways-left-and-back.
                    assert any(abs(bus.position(i)) > 1000 for i in (1, 2, 3, 4))
                    st = await b.call("bw/ugv/base/rpc/state", Empty(), BaseState)
                    assert st.pose == pytest.approx(seen.pose, abs=0.05)

    asyncio.run(main())


def test_bad_goals_are_refused_before_moving() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS) as bus:
            async with node_pair(host="127.0.0.32") as (a, b):
                async with running(BaseService, BaseConfig(port=bus.path, **FAST), a):
                    await until_served(b, "bw/ugv/base/rpc/state", Empty(), BaseState)
                    with pytest.raises(RemoteError, match="pose must be 3 finite numbers"):
                        await b.call(DRIVE, DriveTo(pose=[1.0, float("nan"), 0.0]), BaseState)
                    with pytest.raises(RemoteError, match="beyond max_distance 60 m"):
                        await b.call(DRIVE, DriveTo(pose=[100.0, 0.0, 0.0]), BaseState)
                    with pytest.raises(RemoteError, match="max_speed 9.0 outside 0..4 m/s"):
                        await b.call(DRIVE, DriveTo(pose=[1.0, 0.0, 0.0], max_speed=9.0), BaseState)
                    st = await b.call("bw/ugv/base/rpc/state", Empty(), BaseState)
                    assert st.pose == [0.0, 0.0, 0.0] and st.status == "idle"

    asyncio.run(main())


def test_a_steering_hardware_error_aborts_the_drive_and_the_base_recovers() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS) as bus:
            async with node_pair(host="127.0.0.32") as (a, b):
                async with running(BaseService, BaseConfig(port=bus.path, **FAST), a):
                    await until_served(b, "bw/ugv/base/rpc/state", Empty(), BaseState)
                    call = asyncio.create_task(
                        b.call(DRIVE, DriveTo(pose=[3.0, 0.0, 0.0]), BaseState, timeout=20)
                    )
                    await asyncio.sleep(0.8)
                    bus.inject_hardware_error(3, ct.HW_ELECTRICAL_SHOCK)
                    with pytest.raises(
                        RemoteError,
                        match=r"aborted: .*id 3: hardware error 0x10 \(electrical shock\)",
                    ):
                        await call
                    for _ in range(50):
                        st = await b.call("bw/ugv/base/rpc/state", Empty(), BaseState)
                        if st.status == "idle":
                            break
                        await asyncio.sleep(0.05)
                    assert st.status == "idle" and bus.servos[3].torque
                    here = st.pose
                    st = await b.call(
                        DRIVE, DriveTo(pose=[here[0] + 0.3, here[1], 0.0]), BaseState, timeout=20
                    )
                    assert st.status == "arrived"

    asyncio.run(main())


def test_a_silent_steering_servo_faults_the_base_until_it_answers_again() -> None:
    async def main() -> None:
        with EmulatedBus(UGV_SERVOS) as bus:
            async with node_pair(host="127.0.0.32") as (a, b):
                async with running(BaseService, BaseConfig(port=bus.path, **FAST), a):
                    await until_served(b, "bw/ugv/base/rpc/state", Empty(), BaseState)
                    call = asyncio.create_task(
                        b.call(DRIVE, DriveTo(pose=[2.0, 0.0, 0.0]), BaseState, timeout=20)
                    )
                    await asyncio.sleep(0.5)
                    bus.inject(4, "no_reply")  # until cleared: the servo's cable is out
                    with pytest.raises(RemoteError, match="aborted: .*id 4: no status packet"):
                        await call
                    with pytest.raises(RemoteError, match="cannot drive, .*id 4: no status packet"):
                        await b.call(DRIVE, DriveTo(pose=[0.0, 0.0, 0.0]), BaseState)
                    bus.clear_faults(4)
                    for _ in range(50):
                        st = await b.call("bw/ugv/base/rpc/state", Empty(), BaseState)
                        if st.status == "idle":
                            break
                        await asyncio.sleep(0.05)
                    assert st.status == "idle"

    asyncio.run(main())


def test_on_a_sim_clock_in_coarse_steps_the_base_still_arrives() -> None:
    # The simulated mission's process is loaded: the sim clock moves in steps much longer than
    # the 50 Hz control period. Here the world steps 0.25 s at a time; control and odometry
    # must follow the time that really passed, or the base circles the goal until timeout.
    from runtime.testing import free_tcp_endpoint, loopback_config
    from services.sim.actuators.base import SimBaseConfig, SimBaseService
    from services.sim.service import WorldService, WorldServiceConfig

    async def main() -> None:
        ep = free_tcp_endpoint("127.0.0.33")
        cfg = loopback_config(listen=[ep], clock="sim")
        async with Node.open(cfg, name="a") as a:
            async with Node.open(loopback_config(connect=[ep]), name="b") as b:
                world = WorldServiceConfig(rate=10.0, step=0.25, ugv_start=[-14.0, -8.0, 0.0])
                async with running(WorldService, world, a), running(SimBaseService, SimBaseConfig(), a):  # fmt: skip
                    await until_served(b, "bw/ugv/base/rpc/state", Empty(), BaseState)
                    goal = [-8.97, -17.34, 1.871]
                    st = await b.call(DRIVE, DriveTo(pose=goal), BaseState, timeout=30)
                    assert st.status == "arrived"
                    assert math.hypot(st.pose[0] - goal[0], st.pose[1] - goal[1]) < 0.02
                    assert st.pose[2] == pytest.approx(goal[2], abs=0.02)

    asyncio.run(main())
