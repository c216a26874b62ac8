"""The async driver against the fake controller: motion, gripper IO, contact, faults, recovery."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from drivers.ur import kinematics as kin
from drivers.ur.driver import UrDriver
from drivers.ur.errors import ConnectionLost, MoveFailed, ProtectiveStop, Unreachable
from drivers.ur.peer import FakeUrProcess

from .conftest import TIME_SCALE, UNLOCK_DELAY

HOST = "127.0.0.21"
KILL_HOST = "127.0.0.22"
READY_Q = [0.0, -1.4, 1.5, -1.7, -1.57, 0.0]
pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def loop():
    loop = asyncio.new_event_loop()
    try:
        yield loop
    finally:
        loop.close()


@pytest.fixture(scope="module")
def driver(fake_ur, loop):
    """One connected driver for the module (connect + graceful close cost about 2 s)."""
    arm = UrDriver(HOST)
    loop.run_until_complete(arm.connect())
    try:
        yield arm
    finally:
        loop.run_until_complete(arm.close())


@pytest.fixture
def drive(loop, driver):
    """Run `fn(arm)` to completion on the module's loop."""

    def _run(fn):
        return loop.run_until_complete(asyncio.wait_for(fn(driver), 45))

    return _run


async def started(fake: FakeUrProcess) -> None:
    """Wait until the fake arm moves (under load a fixed sleep may end before the move starts)."""
    for _ in range(500):
        if fake.control("state")["moving"]:
            return
        await asyncio.sleep(0.01)
    raise AssertionError("the arm never started moving")


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 45))


def test_move_j_and_move_l_round_trip(fake_ur, drive):
    async def go(arm):
        st = await arm.move_j(READY_Q)
        assert np.allclose(st.q, READY_Q, atol=1e-6)
        assert np.allclose(st.tcp_pose[:3], kin.forward(READY_Q)[:3], atol=1e-3)
        target = list(st.tcp_pose)
        target[1] += 0.15
        target[2] -= 0.1
        st = await arm.move_l(target, speed=0.25)
        assert np.linalg.norm(np.subtract(st.tcp_pose[:3], target[:3])) < 1e-3
        assert await arm.joints() == pytest.approx(st.q)

    drive(go)


def test_the_event_loop_keeps_running_during_a_move(fake_ur, drive):
    async def go(arm):
        await arm.move_j(READY_Q)
        ticks, gaps = 0, []

        async def ticker():
            nonlocal ticks
            last = time.monotonic()
            while True:
                await asyncio.sleep(0.005)
                now = time.monotonic()
                gaps.append(now - last)
                last, ticks = now, ticks + 1

        task = asyncio.create_task(ticker())
        pose = await arm.tcp_pose()
        pose[2] -= 0.2
        await arm.move_l(pose, speed=0.25)
        task.cancel()
        assert ticks > 10 and max(gaps) < 0.1

    drive(go)


def test_magnets_switch_all_eight_outputs(fake_ur, drive):
    async def go(arm):
        assert await arm.set_magnets(True) & 0xFF == 0xFF
        assert fake_ur.control("state")["digital_out"] & 0xFF == 0xFF
        assert await arm.set_magnets(False) & 0xFF == 0

    drive(go)


def test_move_l_until_contact_stops_on_the_switch(fake_ur, drive):
    async def go(arm):
        st = await arm.move_j(READY_Q)
        top = st.tcp_pose[2] - 0.03
        # Real time here: the stop distance depends on the polling latency in wall time.
        fake_ur.control("time_scale", value=1.0)
        fake_ur.control("surfaces", boxes=[[-2, 2, -2, 2, top]])
        try:
            target = list(st.tcp_pose)
            target[2] -= 0.3
            st = await arm.move_l(target, speed=0.1, until_contact=True)
            assert await arm.contact()
            assert top - 0.01 < st.tcp_pose[2] < top + 0.005
        finally:
            fake_ur.control("surfaces", boxes=[])
            fake_ur.control("time_scale", value=TIME_SCALE)

    drive(go)


def test_stop_mid_move_ends_the_move_with_move_failed(fake_ur, drive):
    async def go(arm):
        st = await arm.move_j(READY_Q)
        target = list(st.tcp_pose)
        target[2] -= 0.3
        move = asyncio.create_task(arm.move_l(target, speed=0.1))
        await started(fake_ur)
        await arm.stop()
        with pytest.raises(MoveFailed, match="stopped on request"):
            await move
        assert (await arm.tcp_pose())[2] > target[2] + 0.05

    drive(go)


def test_protective_stop_mid_move_raises_and_recover_moves_again(fake_ur, drive):
    async def go(arm):
        st = await arm.move_j(READY_Q)
        target = list(st.tcp_pose)
        target[2] -= 0.3
        move = asyncio.create_task(arm.move_l(target, speed=0.1))
        await started(fake_ur)
        fake_ur.control("protective_stop")
        with pytest.raises(ProtectiveStop, match=HOST):
            await move
        with pytest.raises(ProtectiveStop):
            await arm.move_j(READY_Q)
        t0 = time.monotonic()
        st = await arm.recover()
        assert time.monotonic() - t0 >= UNLOCK_DELAY / TIME_SCALE * 0.9
        assert not st.protective_stopped and st.program_running
        await arm.move_l(target, speed=0.25)

    drive(go)


def test_unreachable_targets_are_refused_and_the_next_move_works(fake_ur, drive):
    async def go(arm):
        await arm.move_j(READY_Q)
        with pytest.raises(Unreachable):
            await arm.move_j([0, 0, 7.0, 0, 0, 0])
        with pytest.raises(MoveFailed):
            await arm.move_l([2.5, 0.0, 0.3, 0.0, 3.14, 0.0])
        assert "command 3" in fake_ur.control("state")["messages"][-1]
        st = await arm.move_j(READY_Q)  # the driver restarts the halted control script
        assert st.program_running

    drive(go)


def test_no_controller_is_a_connection_lost_error():
    async def go():
        with pytest.raises(ConnectionLost, match="127.0.0.29"):
            await UrDriver("127.0.0.29").connect()

    run(go())


@pytest.mark.timeout(90)
def test_controller_killed_raises_connection_lost_and_the_driver_reconnects():
    fake = FakeUrProcess(KILL_HOST, time_scale=TIME_SCALE).start()
    try:

        async def go():
            arm = UrDriver(KILL_HOST)
            await arm.connect()
            try:
                st = await arm.move_j(READY_Q)
                target = list(st.tcp_pose)
                target[2] -= 0.3
                move = asyncio.create_task(arm.move_l(target, speed=0.1))
                await started(fake)
                fake.kill()
                with pytest.raises(ConnectionLost, match=KILL_HOST):
                    await move
                assert not arm.connected
                with pytest.raises(ConnectionLost):
                    await arm.status()  # still down: reconnecting fails fast
                fake.start()
                st = await arm.move_j(READY_Q)  # reconnects on demand
                assert arm.connected and st.program_running
            finally:
                await arm.close()

        run(go())
    finally:
        fake.stop()
