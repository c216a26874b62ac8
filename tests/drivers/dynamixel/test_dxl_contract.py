"""Contract: the driver (on the real dynamixel-sdk) against the Protocol 2.0 emulator on a pty."""

from __future__ import annotations

import asyncio
import math
import time

import dynamixel_sdk as sdk
import pytest

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.actuators import BeltDrives, SteeringServos
from drivers.dynamixel.driver import Bus, ServoSpec
from drivers.dynamixel.emulator import EmulatedBus
from drivers.dynamixel.errors import (
    CorruptReply,
    HardwareError,
    ModelMismatch,
    NoReply,
    OutOfRange,
    PortError,
    ServoRejected,
)

pytestmark = pytest.mark.timeout(30)


def _ping(ph: sdk.PacketHandler, port: sdk.PortHandler, dxl_id: int) -> int:
    for _ in range(3):  # one retry or two, as the driver does, for a loaded test machine
        model, comm, _ = ph.ping(port, dxl_id)
        if comm == sdk.COMM_SUCCESS:
            return model
    return -1


def test_plain_sdk_ping_returns_each_servos_model_number(emulator: EmulatedBus) -> None:
    port = sdk.PortHandler(emulator.path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = sdk.PacketHandler(2.0)
    try:
        models = {i: _ping(ph, port, i) for i in range(1, 8)}
        assert models == {1: 54024, 2: 54024, 3: 54024, 4: 54024, 5: 35072, 6: 35072, 7: 35072}
        assert ph.ping(port, 9)[1] == sdk.COMM_RX_TIMEOUT
    finally:
        port.closePort()


def test_model_check_refuses_a_servo_of_the_wrong_model(emulator: EmulatedBus) -> None:
    b = Bus(emulator.path, [ServoSpec(5, ct.H54_200_S500_R)])
    b.open()
    try:
        with pytest.raises(ModelMismatch, match="id 5: is model 35072"):
            b.check_model(5)
    finally:
        b.close()


def test_missing_port_is_a_port_error_naming_the_path(tmp_path) -> None:
    b = Bus(str(tmp_path / "ttyUSB9"), [])
    with pytest.raises(PortError, match="ttyUSB9: cannot open serial port"):
        b.open()


def test_goal_position_is_reached_at_the_configured_velocity(
    bus: Bus, emulator: EmulatedBus
) -> None:
    model = ct.L42_10_S300_R
    bus.set_torque(5, False)
    bus.set_velocity_limit(5, 2 * math.pi)  # one turn per second
    bus.set_torque(5, True)
    start = time.monotonic()
    bus.write_goal(5, 1024)  # a quarter turn: 0.25 s
    while bus.read_present(5) < 1024:
        assert time.monotonic() - start < 2.0
        time.sleep(0.01)
    elapsed = time.monotonic() - start
    assert 0.24 < elapsed < 0.8, elapsed  # 0.25 s plus polling and a loaded machine
    assert model.pulses_to_rad(bus.read_present(5)) == pytest.approx(math.pi / 2, abs=1e-3)


def test_without_torque_the_servo_does_not_move(bus: Bus, emulator: EmulatedBus) -> None:
    bus.write_goal(6, 500)
    time.sleep(0.1)
    assert bus.read_present(6) == 0


def test_steering_angles_go_out_in_one_packet_and_come_back_in_one(
    make_async, emulator: EmulatedBus
) -> None:
    async def main() -> None:
        ab = make_async()
        await ab.open()
        try:
            steer = SteeringServos(ab, velocity_limit_rad_s=20.0)
            await steer.setup()
            target = [0.5, -0.5, 1.2, -1.5]
            before = emulator.packets_seen
            await steer.set_angles(target)
            # SYNC_WRITE has no reply: the call returns once the bytes are out; wait for the bus.
            for _ in range(100):
                if emulator.packets_seen != before:
                    break
                await asyncio.sleep(0.001)
            await asyncio.sleep(0.01)
            assert emulator.packets_seen == before + 1
            await asyncio.sleep(0.3)
            before = emulator.packets_seen
            angles = await steer.read_angles()
            assert emulator.packets_seen == before + 1
            assert angles == pytest.approx(target, abs=1e-4)
        finally:
            await ab.close()

    asyncio.run(main())


def test_goal_outside_the_limits_is_refused_before_anything_is_sent(
    bus: Bus, emulator: EmulatedBus
) -> None:
    before = emulator.packets_seen
    with pytest.raises(OutOfRange, match="id 2: goal 300000 pulses outside"):
        bus.sync_write_goals({1: 0, 2: 300_000})
    assert emulator.packets_seen == before


def test_one_lost_reply_is_retried_transparently(bus: Bus, emulator: EmulatedBus) -> None:
    emulator.inject(3, "no_reply", count=1)
    assert bus.read_present(3) == 0
    emulator.inject(4, "bad_crc", count=1)
    assert bus.ping(4) == 54024
    assert bus.retried == 2


def test_no_reply_is_a_typed_error_and_the_next_call_works(bus: Bus, emulator: EmulatedBus) -> None:
    emulator.inject(3, "no_reply", count=2)  # the first try and its retry
    with pytest.raises(NoReply, match="id 3: no status packet"):
        bus.read_present(3)
    assert bus.read_present(3) == 0


def test_no_reply_in_a_sync_read_names_the_silent_servo(bus: Bus, emulator: EmulatedBus) -> None:
    emulator.inject(2, "no_reply", count=2)
    with pytest.raises(NoReply, match="id 2"):
        bus.sync_read_present([1, 2, 3, 4])
    assert bus.sync_read_present([1, 2, 3, 4]) == {1: 0, 2: 0, 3: 0, 4: 0}


def test_corrupt_crc_is_a_typed_error_and_the_next_call_works(
    bus: Bus, emulator: EmulatedBus
) -> None:
    emulator.inject(4, "bad_crc", count=2)
    with pytest.raises(CorruptReply, match="id 4: corrupt status packet"):
        bus.ping(4)
    assert bus.ping(4) == 54024
    emulator.inject(1, "bad_crc", count=2)
    with pytest.raises(CorruptReply):
        bus.sync_read_present([1, 2, 3, 4])
    assert len(bus.sync_read_present([1, 2, 3, 4])) == 4


def test_hardware_error_is_typed_drops_torque_and_recovers_after_reboot(
    make_async, emulator: EmulatedBus
) -> None:
    async def main() -> None:
        ab = make_async()
        await ab.open()
        try:
            steer = SteeringServos(ab, velocity_limit_rad_s=20.0)
            await steer.setup()
            emulator.inject_hardware_error(2, ct.HW_OVERLOAD | ct.HW_OVERHEATING)
            with pytest.raises(
                HardwareError, match=r"id 2: hardware error 0x24 \(overheating, overload\)"
            ):
                await steer.check_health()
            with pytest.raises(HardwareError) as info:
                await ab.set_torque(2, True)
            assert info.value.bits == 0x24
            await steer.recover()
            await steer.check_health()
            await steer.set_angles([0.0, 0.8, 0.0, 0.0])
            await asyncio.sleep(0.2)
            assert (await steer.read_angles())[1] == pytest.approx(0.8, abs=1e-4)
        finally:
            await ab.close()

    asyncio.run(main())


def test_belt_moves_in_metres_and_refuses_travel_beyond_its_limits(
    make_async, emulator: EmulatedBus
) -> None:
    async def main() -> None:
        ab = make_async()
        await ab.open()
        try:
            belts = BeltDrives(ab, metres_per_rev=1.0, speed_m_s=2.0)
            await belts.setup()
            await belts.move_to(6, 0.41)
            await asyncio.sleep(0.4)
            assert await belts.position(6) == pytest.approx(0.41, abs=1.0 / 4096)
            assert emulator.position(6) == pytest.approx(0.41 * 4096, abs=1)
            with pytest.raises(OutOfRange, match="belt position 0.7 m outside -0.500..0.500"):
                await belts.move_to(7, 0.7)
        finally:
            await ab.close()

    asyncio.run(main())


def test_async_calls_leave_the_event_loop_free(make_async, emulator: EmulatedBus) -> None:
    async def main() -> None:
        ab = make_async()
        await ab.open()
        try:
            emulator.inject(1, "no_reply")  # every call waits the SDK's full timeout
            ticks = 0

            async def ticker() -> None:
                nonlocal ticks
                while True:
                    await asyncio.sleep(0.002)
                    ticks += 1

            t = asyncio.create_task(ticker())
            for _ in range(3):
                with pytest.raises(NoReply):
                    await ab.call(ab.bus.read_present, 1)
            t.cancel()
            assert ticks >= 10  # ~100 ms of timeouts; the loop kept running meanwhile
        finally:
            await ab.close()

    asyncio.run(main())


def test_servo_side_refusals_are_typed_with_the_servos_reason(
    bus: Bus, emulator: EmulatedBus
) -> None:
    # Past the driver's own limit check, straight to the servo: it answers Data Limit Error.
    with pytest.raises(ServoRejected, match="id 5: rejected the instruction: data limit error"):
        bus.write(5, ct.GOAL_POSITION, 4, 3000)
    bus.set_torque(5, True)
    with pytest.raises(ServoRejected, match="access error"):  # EEPROM is locked under torque
        bus.set_velocity_limit(5, 1.0)


def test_a_bus_that_vanishes_is_a_port_error_not_a_traceback(emulator: EmulatedBus) -> None:
    b = Bus(emulator.path, [ServoSpec(1, ct.H54_200_S500_R)])
    b.open()
    try:
        assert b.ping(1) == 54024
        emulator.stop()  # the peer process dies / the USB adapter is pulled
        with pytest.raises((PortError, NoReply)):
            b.ping(1)
    finally:
        b.close()
