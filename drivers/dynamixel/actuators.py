"""The UGV's two uses of the bus: four wheel-steering servos and three storage belt drives.

Both convert units here and nowhere else: steering in radians (0 = wheel straight ahead,
plus a per-servo zero offset in pulses), belts in metres of belt travel from the homed zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.driver import AsyncBus
from drivers.dynamixel.errors import HardwareError, OutOfRange


class SteeringServos:
    """Wheel steering: angles go out in one SYNC_WRITE and come back in one SYNC_READ."""

    def __init__(
        self,
        bus: AsyncBus,
        ids: Sequence[int] = (1, 2, 3, 4),
        offsets: Sequence[int] | None = None,
        velocity_limit_rad_s: float = 3.0,
    ) -> None:
        self.bus = bus
        self.ids = tuple(ids)
        self.offsets = tuple(offsets) if offsets is not None else (0,) * len(self.ids)
        if len(self.offsets) != len(self.ids):
            raise ValueError(f"{len(self.ids)} steering ids but {len(self.offsets)} offsets")
        self.velocity_limit_rad_s = velocity_limit_rad_s

    def _model(self, dxl_id: int) -> ct.Model:
        return self.bus.bus.servos[dxl_id].model

    async def setup(self) -> None:
        """Ping and model check, velocity limit, hold the present angle, torque on."""
        b = self.bus.bus
        for dxl_id in self.ids:
            await self.bus.call(b.check_model, dxl_id)
            await self.bus.call(b.set_torque, dxl_id, False)
            await self.bus.call(b.set_velocity_limit, dxl_id, self.velocity_limit_rad_s)
            here = await self.bus.call(b.read_present, dxl_id)
            await self.bus.call(b.write_goal, dxl_id, here)
            await self.bus.call(b.set_torque, dxl_id, True)

    def to_pulses(self, angles: Sequence[float]) -> dict[int, int]:
        if len(angles) != len(self.ids):
            raise ValueError(f"expected {len(self.ids)} steering angles, got {len(angles)}")
        out = {}
        for dxl_id, off, a in zip(self.ids, self.offsets, angles, strict=True):
            if not math.isfinite(a):
                raise OutOfRange(self.bus.bus.port_name, dxl_id, f"steering angle {a}")
            out[dxl_id] = self._model(dxl_id).rad_to_pulses(a) + off
        return out

    async def set_angles(self, angles: Sequence[float]) -> None:
        await self.bus.call(self.bus.bus.sync_write_goals, self.to_pulses(angles))

    async def read_angles(self) -> list[float]:
        raw = await self.bus.call(self.bus.bus.sync_read_present, self.ids)
        return [
            self._model(i).pulses_to_rad(raw[i] - off)
            for i, off in zip(self.ids, self.offsets, strict=True)
        ]

    async def check_health(self) -> None:
        """One SYNC_READ of Hardware Error Status; raise for the first servo with bits set."""
        b = self.bus.bus
        bits = await self.bus.call(b.sync_read_hardware_errors, self.ids)
        for dxl_id, v in bits.items():
            if v:
                raise HardwareError(
                    b.port_name, dxl_id, v, self._model(dxl_id).describe_hardware_error(v)
                )

    async def recover(self) -> None:
        bits = await self.bus.call(self.bus.bus.sync_read_hardware_errors, self.ids)
        for dxl_id, v in bits.items():
            if v:
                await self.bus.recover(dxl_id, self.velocity_limit_rad_s)


class BeltDrives:
    """Storage compartments: each L42 turns a pulley that moves a compartment along a belt."""

    def __init__(
        self,
        bus: AsyncBus,
        ids: Sequence[int] = (5, 6, 7),
        metres_per_rev: float = 1.0,
        zero_pulses: Mapping[int, int] | None = None,
        speed_m_s: float = 0.3,
    ) -> None:
        self.bus = bus
        self.ids = tuple(ids)
        self.metres_per_rev = metres_per_rev
        self.zero = {i: (zero_pulses or {}).get(i, 0) for i in self.ids}
        self.speed_m_s = speed_m_s

    def _model(self, dxl_id: int) -> ct.Model:
        return self.bus.bus.servos[dxl_id].model

    def metres_to_pulses(self, dxl_id: int, metres: float) -> int:
        return (
            round(metres / self.metres_per_rev * self._model(dxl_id).pulses_per_rev)
            + self.zero[dxl_id]
        )

    def pulses_to_metres(self, dxl_id: int, pulses: int) -> float:
        return (
            (pulses - self.zero[dxl_id]) / self._model(dxl_id).pulses_per_rev * self.metres_per_rev
        )

    def travel(self, dxl_id: int) -> tuple[float, float]:
        """The belt travel the servo's position limits allow, in metres."""
        m = self._model(dxl_id)
        return self.pulses_to_metres(dxl_id, m.min_position), self.pulses_to_metres(
            dxl_id, m.max_position
        )

    async def setup(self) -> None:
        b = self.bus.bus
        rad_s = self.speed_m_s / self.metres_per_rev * 2 * math.pi
        for dxl_id in self.ids:
            await self.bus.call(b.check_model, dxl_id)
            await self.bus.call(b.set_torque, dxl_id, False)
            await self.bus.call(b.set_velocity_limit, dxl_id, rad_s)
            here = await self.bus.call(b.read_present, dxl_id)
            await self.bus.call(b.write_goal, dxl_id, here)
            await self.bus.call(b.set_torque, dxl_id, True)

    async def move_to(self, dxl_id: int, metres: float) -> None:
        lo, hi = self.travel(dxl_id)
        if not (math.isfinite(metres) and lo <= metres <= hi):
            raise OutOfRange(
                self.bus.bus.port_name,
                dxl_id,
                f"belt position {metres} m outside {lo:.3f}..{hi:.3f} m",
            )
        await self.bus.call(self.bus.bus.write_goal, dxl_id, self.metres_to_pulses(dxl_id, metres))

    async def position(self, dxl_id: int) -> float:
        return self.pulses_to_metres(dxl_id, await self.bus.call(self.bus.bus.read_present, dxl_id))

    async def positions(self) -> dict[int, float]:
        raw = await self.bus.call(self.bus.bus.sync_read_present, self.ids)
        return {i: self.pulses_to_metres(i, v) for i, v in raw.items()}
