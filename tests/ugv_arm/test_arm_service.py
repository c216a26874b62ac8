"""The arm + gripper service over real Zenoh sessions, driving the fake UR controller."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from drivers.ur import kinematics as kin
from drivers.ur.peer import FakeUrProcess
from runtime import RemoteError
from runtime.testing import node_pair, running
from services.ugv_arm.messages import (
    ArmState,
    Grip,
    GripperState,
    MoveJ,
    MoveL,
    MoveResult,
    Recover,
    Release,
)
from services.ugv_arm.service import ArmConfig, ArmService

HOST = "127.0.0.24"
READY_Q = [0.0, -1.4, 1.5, -1.7, -1.57, 0.0]
pytestmark = pytest.mark.timeout(90)


def test_arm_and_gripper_rpcs_move_validate_and_recover():
    fake = FakeUrProcess(HOST, time_scale=10.0, unlock_delay=1.0).start()

    async def main() -> None:
        async with node_pair(host=HOST) as (a, b):
            async with running(ArmService, ArmConfig(host=HOST, state_hz=20.0), a):
                state = b.subscribe("bw/ugv/arm/state", ArmState, maxsize=4)
                grip_state = b.subscribe("bw/ugv/gripper/state", GripperState, maxsize=4)

                async def call(method, req, resp, timeout=20.0):
                    return await b.call(f"bw/ugv/{method}", req, resp, timeout=timeout)

                r = await call("arm/rpc/move_j", MoveJ(q=READY_Q), MoveResult)
                assert np.allclose(r.tcp_pose[:3], kin.forward(READY_Q)[:3], atol=1e-3)
                st = await state.recv(timeout=3)
                assert st.connected and len(st.q) == 6

                # To a TCP pose on the other side of the base: no straight line gets there,
                # a joint-space move does (and comes back).
                ready = list(r.tcp_pose)
                behind = [-ready[0], -ready[1], *ready[2:]]
                with pytest.raises(RemoteError, match="no joint solution on the line"):
                    await call("arm/rpc/move_l", MoveL(pose=behind), MoveResult)
                r = await call("arm/rpc/move_j", MoveJ(pose=behind, speed=2.0), MoveResult)
                assert np.allclose(r.tcp_pose[:3], behind[:3], atol=1e-3)
                assert np.allclose(fake.control("state")["tcp_pose"][:3], behind[:3], atol=1e-3)
                r = await call("arm/rpc/move_j", MoveJ(pose=ready, speed=2.0), MoveResult)
                assert np.allclose(r.tcp_pose[:3], ready[:3], atol=1e-3)
                with pytest.raises(RemoteError, match="exactly one") as info:
                    await call("arm/rpc/move_j", MoveJ(q=READY_Q, pose=ready), MoveResult)
                assert info.value.kind == "ValueError"

                # Lower onto a brick top until the contact switch closes, grip, lift, release.
                top = r.tcp_pose[2] - 0.05
                fake.control("surfaces", boxes=[[-2, 2, -2, 2, top]])
                down = list(r.tcp_pose)
                down[2] -= 0.3
                # Real time for the descent: the stop distance is the polling latency (wall
                # time) times the speed, and the fake protective-stops 3 cm into a surface.
                fake.control("time_scale", value=1.0)
                r = await call(
                    "arm/rpc/move_l", MoveL(pose=down, speed=0.1, until_contact=True), MoveResult
                )
                fake.control("time_scale", value=10.0)
                assert r.contact and r.tcp_pose[2] < top + 0.005
                g = await call("gripper/rpc/grip", Grip(), GripperState)
                assert g.magnets and g.contact
                assert fake.control("state")["digital_out"] & 0xFF == 0xFF
                gs = await grip_state.recv(timeout=3)
                assert gs.connected
                g = await call("gripper/rpc/release", Release(), GripperState)
                assert not g.magnets
                fake.control("surfaces", boxes=[])
                with pytest.raises(RemoteError, match="contact switch") as info:
                    await call("gripper/rpc/grip", Grip(), GripperState)
                assert info.value.kind == "UrError"

                # Requests that must not move the arm.
                before = fake.control("state")["q"]
                for req, match, kind in [
                    (MoveL(pose=[1.7, 0, 0.3, 0, 3.14, 0]), "reach is 1.300 m", "Unreachable"),
                    (MoveL(pose=down, speed=4.0), "speed 4 m/s outside", "ValueError"),
                    (MoveL(pose=[0.1, 0.2]), "expected 6 numbers", "ValueError"),
                ]:
                    with pytest.raises(RemoteError, match=match) as info:
                        await call("arm/rpc/move_l", req, MoveResult)
                    assert info.value.kind == kind
                with pytest.raises(RemoteError, match=r"joint\(s\) \[1\]"):
                    await call("arm/rpc/move_j", MoveJ(q=[0, 9, 0, 0, 0, 0]), MoveResult)
                assert fake.control("state")["q"] == before

                # A protective stop mid-move is a typed error; recover, then the arm moves.
                up = list(r.tcp_pose)
                up[2] += 0.3
                move = asyncio.create_task(
                    call("arm/rpc/move_l", MoveL(pose=up, speed=0.1), MoveResult)
                )
                for _ in range(500):  # wait for the motion to start (a fixed sleep is racy)
                    if fake.control("state")["moving"]:
                        break
                    await asyncio.sleep(0.01)
                with pytest.raises(RemoteError, match="busy"):
                    await call("arm/rpc/move_j", MoveJ(q=READY_Q), MoveResult)
                fake.control("protective_stop")
                with pytest.raises(RemoteError) as info:
                    await move
                assert info.value.kind == "ProtectiveStop"
                st = await call("arm/rpc/recover", Recover(), ArmState)
                assert not st.protective_stop and st.program_running
                await call("arm/rpc/move_j", MoveJ(q=READY_Q), MoveResult)

    try:
        asyncio.run(main())
    finally:
        fake.stop()


def test_setup_without_a_controller_fails_with_one_clear_line():
    from drivers.ur.errors import UrError

    async def main() -> None:
        async with node_pair(host="127.0.0.26") as (a, _):
            svc = ArmService(a, ArmConfig(host="127.0.0.26"))
            try:
                with pytest.raises(UrError) as info:
                    await svc.setup()
            finally:
                await svc.shutdown()
            msg = str(info.value)
            assert msg.startswith("services.arm: UR 127.0.0.26: ") and "\n" not in msg

    asyncio.run(main())


def test_state_reports_a_lost_controller_and_the_service_reconnects():
    host = "127.0.0.27"
    fake = FakeUrProcess(host, time_scale=10.0).start()

    async def main() -> None:
        async with node_pair(host=host) as (a, b):
            cfg = ArmConfig(host=host, state_hz=20.0, reconnect_period=0.2)
            async with running(ArmService, cfg, a):
                state = b.subscribe("bw/ugv/arm/state", ArmState, maxsize=1)

                async def until(pred, what):
                    for _ in range(200):
                        st = await state.recv(timeout=5)
                        if pred(st):
                            return st
                    raise AssertionError(f"state never showed {what}")

                await until(lambda s: s.connected, "connected")
                fake.kill()
                st = await until(lambda s: not s.connected, "the lost controller")
                assert host in st.error
                fake.start()
                await until(lambda s: s.connected and s.program_running, "a reconnect")
                r = await b.call("bw/ugv/arm/rpc/move_j", MoveJ(q=READY_Q), MoveResult, timeout=20)
                assert np.allclose(r.q, READY_Q, atol=1e-3)

    try:
        asyncio.run(main())
    finally:
        fake.stop()
