"""Async UR arm + gripper driver on ur-rtde (rtde_control, rtde_receive, rtde_io).

The ur-rtde clients live in a child process (`_worker`, reached through `_link`); every call
has a deadline, so the event loop never blocks and a hung or dead controller ends as ConnectionLost
(the child is killed) instead of a frozen service. Motions are sent asynchronously and then
watched: progress, safety status and the contact switch are polled, so stop() works mid-move
and a protective stop mid-move raises ProtectiveStop.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.ur import kinematics as kin
from drivers.ur._link import WorkerLink
from drivers.ur.errors import (
    ConnectionLost,
    EmergencyStop,
    MoveFailed,
    ProtectiveStop,
    Unreachable,
    UrError,
)

SAFETY_PROTECTIVE_STOPPED = 1 << 2
SAFETY_EMERGENCY_STOPPED = 1 << 7
POSITION_TOLERANCE = 1e-3  # m, arrival check of moveL
JOINT_TOLERANCE = 1e-3  # rad, arrival check of moveJ
REST_SPEED = 1e-3  # rad/s: every joint slower than this counts as at rest
CONTACT_DECEL = 5.0  # m/s^2: brake hard once the contact switch closes


@dataclass(frozen=True)
class ArmStatus:
    connected: bool
    q: list[float]
    qd: list[float]
    tcp_pose: list[float]
    robot_mode: int
    safety_status_bits: int
    protective_stop: bool
    emergency_stop: bool
    runtime_state: int
    digital_in: int
    digital_out: int
    async_running: bool
    program_running: bool

    @property
    def protective_stopped(self) -> bool:
        return self.protective_stop or bool(self.safety_status_bits & SAFETY_PROTECTIVE_STOPPED)

    @property
    def emergency_stopped(self) -> bool:
        return self.emergency_stop or bool(self.safety_status_bits & SAFETY_EMERGENCY_STOPPED)


class UrDriver:
    """One UR controller at `host`. Use `async with UrDriver(host) as arm:` or connect()/close()."""

    def __init__(
        self,
        host: str,
        *,
        frequency: float = 125.0,
        magnet_outputs: tuple[int, ...] = tuple(range(8)),
        contact_input: int = 0,
        call_timeout: float = 3.0,
        connect_timeout: float = 15.0,
        poll_period: float = 0.008,
        worker_output: bool = False,
    ) -> None:
        self.host = host
        self.frequency = frequency
        self.magnet_outputs = magnet_outputs
        self.contact_input = contact_input
        self.call_timeout = call_timeout
        self.connect_timeout = connect_timeout
        self.poll_period = poll_period
        self.worker_output = worker_output
        self._link = WorkerLink(host, frequency, worker_output)
        self._connect_lock = asyncio.Lock()
        self._stop_requested = False

    async def __aenter__(self) -> UrDriver:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def connected(self) -> bool:
        return self._link.alive

    async def connect(self) -> None:
        """Start the worker and connect all three interfaces; ConnectionLost if it cannot."""
        async with self._connect_lock:
            if not self._link.alive:
                await self._link.start(self.connect_timeout)

    async def close(self) -> None:
        """Stop the control script and the worker (clients go before any controller does)."""
        await self._link.close()

    def _kill(self) -> None:
        self._link.kill()

    async def _call(self, method: str, *args: Any, timeout: float | None = None) -> Any:
        if not self._link.alive:
            await self.connect()
        return await self._link.call(method, args, timeout or self.call_timeout)

    # -- state ----------------------------------------------------------------------------
    async def status(self) -> ArmStatus:
        st = ArmStatus(**await self._call("status"))
        if not st.connected:
            self._kill()
            raise ConnectionLost(f"UR {self.host}: lost the RTDE connection")
        return st

    async def tcp_pose(self) -> list[float]:
        return (await self.status()).tcp_pose

    async def joints(self) -> list[float]:
        return (await self.status()).q

    async def contact(self) -> bool:
        return bool((await self.status()).digital_in >> self.contact_input & 1)

    def _check_safety(self, st: ArmStatus) -> None:
        if st.emergency_stopped:
            raise EmergencyStop(f"UR {self.host}: emergency stop is active")
        if st.protective_stopped:
            raise ProtectiveStop(f"UR {self.host}: protective stop (arm halted at {_fmt(st.q)})")

    # -- motion ---------------------------------------------------------------------------
    async def move_j(
        self, q: list[float], speed: float = 1.05, accel: float = 1.4, timeout: float = 120.0
    ) -> ArmStatus:
        if len(q) != 6 or not kin.within_limits(q):
            raise Unreachable(f"UR {self.host}: joint target {_fmt(q)} is outside +-2 pi")
        st = await self._move("move_j", list(map(float, q)), speed, accel, timeout, False)
        if np.max(np.abs(np.subtract(st.q, q))) > JOINT_TOLERANCE:
            raise MoveFailed(f"UR {self.host}: moveJ stopped at {_fmt(st.q)}, short of {_fmt(q)}")
        return st

    async def move_l(
        self,
        pose: list[float],
        speed: float = 0.25,
        accel: float = 1.2,
        timeout: float = 120.0,
        until_contact: bool = False,
    ) -> ArmStatus:
        """Straight TCP line to pose. With until_contact, stop as soon as the switch closes."""
        if len(pose) != 6:
            raise Unreachable(f"UR {self.host}: a pose has 6 numbers, got {len(pose)}")
        st = await self._move(
            "move_l", list(map(float, pose)), speed, accel, timeout, until_contact
        )
        if until_contact and st.digital_in >> self.contact_input & 1:
            return st
        if np.linalg.norm(np.subtract(st.tcp_pose[:3], pose[:3])) > POSITION_TOLERANCE:
            what = "no contact before the target" if until_contact else "stopped short"
            raise MoveFailed(
                f"UR {self.host}: moveL {what}: at {_fmt(st.tcp_pose)}, target {_fmt(pose)}"
            )
        return st

    async def _move(
        self,
        method: str,
        target: list[float],
        speed: float,
        accel: float,
        timeout: float,
        until_contact: bool,
    ) -> ArmStatus:
        st = await self.status()
        self._check_safety(st)
        if not st.program_running:
            await self._restart_program()
        self._stop_requested = False
        if not await self._call(method, target, speed, accel):
            await asyncio.sleep(0.05)  # the safety bits may trail on the receive stream
            st = await self.status()
            self._check_safety(st)
            raise MoveFailed(f"UR {self.host}: controller refused {method} to {_fmt(target)}")
        deadline = time.monotonic() + timeout
        while True:
            st = await self.status()
            self._check_safety(st)
            if until_contact and st.digital_in >> self.contact_input & 1:
                await self._call("stop_l", CONTACT_DECEL, timeout=10.0)
                return await self._at_rest()
            if not st.async_running:
                st = await self._at_rest()
                break
            if not st.program_running:
                await asyncio.sleep(0.05)  # the safety bits may trail on the receive stream
                self._check_safety(await self.status())
                raise MoveFailed(f"UR {self.host}: control program stopped during {method}")
            if time.monotonic() > deadline:
                await self.stop()
                raise MoveFailed(f"UR {self.host}: {method} did not finish within {timeout:g} s")
            await asyncio.sleep(self.poll_period)
        if self._stop_requested:
            raise MoveFailed(f"UR {self.host}: {method} stopped on request at {_fmt(st.tcp_pose)}")
        return st

    async def _at_rest(self, timeout: float = 1.0) -> ArmStatus:
        """Status once the receive stream shows the arm still: it may lag the control stream."""
        deadline = time.monotonic() + timeout
        while True:
            st = await self.status()
            self._check_safety(st)
            if max(map(abs, st.qd)) < REST_SPEED or time.monotonic() > deadline:
                return st
            await asyncio.sleep(self.poll_period)

    async def stop(self, decel: float = 3.0) -> None:
        """Brake the running motion (stopL); the move in progress ends with MoveFailed."""
        self._stop_requested = True
        st = await self.status()
        if st.program_running and not st.protective_stopped:
            await self._call("stop_l", decel, timeout=10.0)

    async def _restart_program(self) -> None:
        await self._call("reupload", timeout=10.0)
        deadline = time.monotonic() + 5.0
        while not (await self.status()).program_running:
            if time.monotonic() > deadline:
                raise MoveFailed(f"UR {self.host}: control script does not start")
            await asyncio.sleep(0.01)

    async def recover(self, timeout: float = 10.0) -> ArmStatus:
        """Unlock a protective stop (retrying while the controller's wait runs), restart the script."""
        deadline = time.monotonic() + timeout
        while (await self.status()).protective_stopped:
            reply = await self._call("dashboard", "unlock protective stop")
            if reply.startswith("Protective stop releasing"):
                break
            if time.monotonic() > deadline:
                raise ProtectiveStop(f"UR {self.host}: cannot unlock the protective stop: {reply}")
            await asyncio.sleep(0.1)
        await self._call("dashboard", "close safety popup")
        st = await self.status()
        if not st.program_running:
            await self._restart_program()
        return await self.status()

    async def set_tcp(self, offset: list[float]) -> None:
        if not await self._call("set_tcp", list(map(float, offset))):
            raise MoveFailed(f"UR {self.host}: setTcp refused")

    # -- gripper --------------------------------------------------------------------------
    async def set_magnets(self, on: bool) -> int:
        """Switch all gripper magnets; returns the digital output bits read back."""
        if not await self._call("set_outputs", list(self.magnet_outputs), bool(on)):
            raise UrError(f"UR {self.host}: setting digital outputs failed")
        mask = sum(1 << i for i in self.magnet_outputs)
        deadline = time.monotonic() + 1.0
        while True:
            st = await self.status()
            if (st.digital_out & mask) == (mask if on else 0):
                return st.digital_out
            if time.monotonic() > deadline:
                raise UrError(f"UR {self.host}: magnets did not switch {'on' if on else 'off'}")
            await asyncio.sleep(self.poll_period)


def _fmt(v: list[float]) -> str:
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"
