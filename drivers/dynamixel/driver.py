"""Dynamixel Protocol 2.0 driver on dynamixel-sdk, with an async API.

`Bus` is the blocking layer: one PortHandler, every SDK result turned into a typed error.
`AsyncBus` runs those calls on one worker thread per port (the SDK busy-polls the serial
port for ~34 ms at most, so it must never run on the event loop; one thread per port keeps
transactions on the half-duplex bus strictly one after another).
"""

from __future__ import annotations

import asyncio
import contextlib
import termios
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TypeVar

import dynamixel_sdk as sdk
import serial

from drivers.dynamixel import control_table as ct
from drivers.dynamixel import protocol as p
from drivers.dynamixel.errors import (
    CorruptReply,
    DynamixelError,
    HardwareError,
    ModelMismatch,
    NoReply,
    OutOfRange,
    PortError,
    ServoRejected,
)

T = TypeVar("T")

_STATUS_TEXT = {
    p.ERR_RESULT_FAIL: "result fail",
    p.ERR_INSTRUCTION: "instruction error",
    p.ERR_CRC: "CRC error in the instruction",
    p.ERR_DATA_RANGE: "data range error",
    p.ERR_DATA_LENGTH: "data length error",
    p.ERR_DATA_LIMIT: "data limit error",
    p.ERR_ACCESS: "access error",
}


@dataclass(frozen=True)
class ServoSpec:
    dxl_id: int
    model: ct.Model


class Bus:
    """Blocking access to the servos on one serial port. Not thread-safe: use one thread."""

    def __init__(
        self, port: str, servos: Iterable[ServoSpec], baudrate: int = 1_000_000, retries: int = 1
    ) -> None:
        self.port_name = port
        self.baudrate = baudrate
        # A lost or corrupt status packet is retried this many times before it is an error.
        # Every instruction retried here is idempotent (ping, read, write of the same value,
        # sync read); REBOOT is not retried.
        self.retries = retries
        self.retried = 0
        self.servos = {s.dxl_id: s for s in servos}
        self._port = sdk.PortHandler(port)
        self._ph = sdk.PacketHandler(2.0)
        self._open = False

    # -- port ------------------------------------------------------------------------------
    def open(self) -> None:
        try:
            ok = self._port.openPort()
        except (serial.SerialException, OSError, termios.error) as e:
            raise PortError(self.port_name, None, f"cannot open serial port: {e}") from None
        if not ok or not self._port.setBaudRate(self.baudrate):
            raise PortError(self.port_name, None, f"baud rate {self.baudrate} not supported")
        self._open = True

    def close(self) -> None:
        if self._open:
            self._open = False
            with contextlib.suppress(serial.SerialException, OSError, termios.error):
                self._port.closePort()

    # -- result checking -------------------------------------------------------------------
    def _check(self, dxl_id: int | None, comm: int, error: int = 0) -> None:
        if comm != sdk.COMM_SUCCESS:
            # A late or partial reply must not be read as the answer to the next request.
            self._clear()
            text = self._ph.getTxRxResult(comm)
            if comm == sdk.COMM_RX_TIMEOUT:
                raise NoReply(self.port_name, dxl_id, f"no status packet ({text})")
            if comm == sdk.COMM_RX_CORRUPT:
                raise CorruptReply(self.port_name, dxl_id, f"corrupt status packet ({text})")
            raise DynamixelError(self.port_name, dxl_id, text)
        if dxl_id is None or not error:
            return
        if error & p.ALERT:
            bits = self.hardware_error(dxl_id)
            model = self.servos[dxl_id].model if dxl_id in self.servos else ct.H54_200_S500_R
            raise HardwareError(self.port_name, dxl_id, bits, model.describe_hardware_error(bits))
        code = error & 0x7F
        raise ServoRejected(self.port_name, dxl_id, code, _STATUS_TEXT.get(code, "unknown error"))

    def _again(self, attempt: Callable[[], tuple], comm_at: int = 1) -> tuple:
        """Run one SDK transaction, repeating it on timeout or corruption; returns its result.
        `comm_at` is where the SDK puts the communication result in the tuple it returns."""
        for n in range(self.retries + 1):
            try:
                result = attempt()
            except (serial.SerialException, OSError, termios.error) as e:
                # The adapter was unplugged, or the peer's pty closed under us.
                raise PortError(self.port_name, None, f"serial port failed: {e}") from None
            comm = result[comm_at]
            if comm not in (sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT) or n == self.retries:
                return result
            self.retried += 1
            self._clear()
        raise AssertionError("unreachable")

    def _clear(self) -> None:
        try:
            self._port.clearPort()
        except (serial.SerialException, OSError, termios.error) as e:
            raise PortError(self.port_name, None, f"serial port failed: {e}") from None

    def _spec(self, dxl_id: int) -> ServoSpec:
        try:
            return self.servos[dxl_id]
        except KeyError:
            raise DynamixelError(self.port_name, dxl_id, "not configured on this bus") from None

    # -- single-servo access ---------------------------------------------------------------
    def ping(self, dxl_id: int) -> int:
        model, comm, err = self._again(lambda: self._ph.ping(self._port, dxl_id))
        self._check(dxl_id, comm, err)
        return model

    def check_model(self, dxl_id: int) -> None:
        want = self._spec(dxl_id).model
        got = self.ping(dxl_id)
        if got != want.number:
            name = ct.MODELS[got].name if got in ct.MODELS else "unknown model"
            raise ModelMismatch(
                self.port_name,
                dxl_id,
                f"is model {got} ({name}), configured {want.number} ({want.name})",
            )

    def read(self, dxl_id: int, addr: int, size: int) -> int:
        fn = {1: self._ph.read1ByteTxRx, 2: self._ph.read2ByteTxRx, 4: self._ph.read4ByteTxRx}[size]
        value, comm, err = self._again(lambda: fn(self._port, dxl_id, addr))
        # Reading the hardware-error register must not recurse on its own alert bit.
        self._check(dxl_id, comm, 0 if addr == ct.HARDWARE_ERROR else err)
        return value

    def write(self, dxl_id: int, addr: int, size: int, value: int) -> None:
        fn = {1: self._ph.write1ByteTxRx, 2: self._ph.write2ByteTxRx, 4: self._ph.write4ByteTxRx}[
            size
        ]
        raw = value & ((1 << (8 * size)) - 1)
        comm, err = self._again(lambda: fn(self._port, dxl_id, addr, raw), comm_at=0)
        self._check(dxl_id, comm, err)

    def hardware_error(self, dxl_id: int) -> int:
        return self.read(dxl_id, ct.HARDWARE_ERROR, 1)

    def set_torque(self, dxl_id: int, on: bool) -> None:
        self.write(dxl_id, ct.TORQUE_ENABLE, 1, int(on))

    def set_velocity_limit(self, dxl_id: int, rad_s: float) -> None:
        """Velocity Limit (EEPROM): torque must be off. Also caps every later move's speed."""
        model = self._spec(dxl_id).model
        units = model.rad_s_to_units(rad_s)
        if not 0 < units <= 2**31 - 1:
            raise OutOfRange(self.port_name, dxl_id, f"velocity limit {rad_s} rad/s")
        self.write(dxl_id, ct.VELOCITY_LIMIT, 4, units)

    def set_move_velocity(self, dxl_id: int, rad_s: float) -> None:
        """Goal Velocity: in position mode, the speed of the following moves (PRO firmware)."""
        model = self._spec(dxl_id).model
        self.write(dxl_id, ct.GOAL_VELOCITY, 4, model.rad_s_to_units(abs(rad_s)))

    def check_goal(self, dxl_id: int, pulses: int) -> None:
        m = self._spec(dxl_id).model
        if not m.min_position <= pulses <= m.max_position:
            raise OutOfRange(
                self.port_name,
                dxl_id,
                f"goal {pulses} pulses outside {m.min_position}..{m.max_position}",
            )

    def write_goal(self, dxl_id: int, pulses: int) -> None:
        self.check_goal(dxl_id, pulses)
        self.write(dxl_id, ct.GOAL_POSITION, 4, pulses)

    def read_present(self, dxl_id: int) -> int:
        return p.signed(self.read(dxl_id, ct.PRESENT_POSITION, 4), 4)

    def reboot(self, dxl_id: int) -> None:
        comm, err = self._ph.reboot(self._port, dxl_id)
        # The reply to REBOOT still carries the alert bit of the error it is clearing.
        self._check(dxl_id, comm, err & 0x7F)

    # -- group access (one packet for all servos) ------------------------------------------
    def sync_write_goals(self, goals: Mapping[int, int]) -> None:
        for dxl_id, pulses in goals.items():
            self.check_goal(dxl_id, pulses)
        gw = sdk.GroupSyncWrite(self._port, self._ph, ct.GOAL_POSITION, 4)
        for dxl_id, pulses in goals.items():
            gw.addParam(dxl_id, list(p.u32(pulses)))
        self._check(None, self._again(lambda: (gw.txPacket(),), comm_at=0)[0])

    def sync_read(self, ids: Sequence[int], addr: int, size: int) -> dict[int, int]:
        """One SYNC_READ for all `ids`; values unsigned. Raises for the first servo that fails."""
        gr = sdk.GroupSyncRead(self._port, self._ph, addr, size)
        for dxl_id in ids:
            gr.addParam(dxl_id)
        (comm,) = self._again(lambda: (gr.txRxPacket(),), comm_at=0)
        if comm != sdk.COMM_SUCCESS:
            # The SDK stops at the first servo that did not answer; name it.
            missing = next((i for i in ids if len(gr.data_dict.get(i) or ()) < size), None)
            self._check(missing, comm)
        return {i: gr.getData(i, addr, size) for i in ids}

    def sync_read_present(self, ids: Sequence[int]) -> dict[int, int]:
        raw = self.sync_read(ids, ct.PRESENT_POSITION, 4)
        return {i: p.signed(v, 4) for i, v in raw.items()}

    def sync_read_hardware_errors(self, ids: Sequence[int]) -> dict[int, int]:
        """GroupSyncRead drops status error bytes, so the alert must be read from the register."""
        return self.sync_read(ids, ct.HARDWARE_ERROR, 1)


class AsyncBus:
    """The async face of a `Bus`: every call runs on the bus's own worker thread."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"dxl:{bus.port_name}")
        self.last_call_s = 0.0

    async def call(self, fn: Callable[..., T], *args: object) -> T:
        def timed() -> T:
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                self.last_call_s = time.perf_counter() - t0

        return await asyncio.get_running_loop().run_in_executor(self._pool, timed)

    async def open(self) -> None:
        await self.call(self.bus.open)

    async def close(self) -> None:
        try:
            await self.call(self.bus.close)
        finally:
            self._pool.shutdown(wait=True)

    async def check_models(self) -> None:
        for dxl_id in self.bus.servos:
            await self.call(self.bus.check_model, dxl_id)

    async def set_torque(self, dxl_id: int, on: bool) -> None:
        await self.call(self.bus.set_torque, dxl_id, on)

    async def recover(self, dxl_id: int, velocity_limit_rad_s: float | None = None) -> None:
        """Reboot a servo out of a hardware error and bring it back to holding torque."""
        await self.call(self.bus.reboot, dxl_id)
        # The ROBOTIS e-Manual gives no reboot time for PRO servos; poll ping until it answers.
        for _ in range(20):
            try:
                await self.call(self.bus.check_model, dxl_id)
                break
            except NoReply:
                await asyncio.sleep(0.05)
        else:
            raise NoReply(self.bus.port_name, dxl_id, "did not come back after reboot")
        if velocity_limit_rad_s is not None:
            await self.call(self.bus.set_velocity_limit, dxl_id, velocity_limit_rad_s)
        # Hold where it is rather than jump to a stale goal.
        here = await self.call(self.bus.read_present, dxl_id)
        await self.call(self.bus.write_goal, dxl_id, here)
        await self.call(self.bus.set_torque, dxl_id, True)
