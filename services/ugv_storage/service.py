"""The storage: `bw/ugv/storage/rpc/move_compartment` and `bw/ugv/storage/state`.

Thin: the layout core turns (compartment, bin) into a belt position, the belt drive moves
there, and the RPC answers once the servo reports the position (or fails with the typed
device error: hardware error, no reply, timeout).
"""

from __future__ import annotations

import asyncio
import contextlib
import math

import msgspec

from drivers.dynamixel import control_table as ct
from drivers.dynamixel import shared
from drivers.dynamixel.actuators import BeltDrives
from drivers.dynamixel.driver import AsyncBus, ServoSpec
from drivers.dynamixel.errors import DynamixelError, HardwareError
from runtime import ConfigError, DeviceError, Node, Service
from services.ugv_storage.layout import StorageLayout
from services.ugv_storage.messages import Empty, MoveCompartment, StorageState


class StorageConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    port: str = "/dev/ttyUSB0"
    baudrate: int = 1_000_000
    belt_ids: list[int] = msgspec.field(default_factory=lambda: [5, 6, 7])  # compartment 0, 1, 2
    metres_per_rev: float = 1.0  # belt travel per servo turn (pulley x gearing; an assumption)
    speed: float = 0.3  # m/s
    pitch: float = 0.205  # m between bins (Lenz et al. 2020)
    reach: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    tolerance: float = 0.002  # m: arrived
    timeout_margin: float = 2.0  # s on top of distance / speed
    state_hz: float = 5.0


class StorageService(Service):
    name = "storage"
    Config = StorageConfig

    def __init__(self, node: Node, config: StorageConfig) -> None:
        super().__init__(node, config)
        try:
            self.layout = StorageLayout(
                compartments=len(config.belt_ids), pitch=config.pitch, reach=tuple(config.reach)
            )
        except ValueError as e:
            raise ConfigError(f"services.storage: {e}") from None
        if config.metres_per_rev <= 0 or config.speed <= 0:
            raise ConfigError("services.storage: metres_per_rev and speed must be > 0")
        self.bus: AsyncBus | None = None
        self.belts: BeltDrives | None = None
        self._locks = [asyncio.Lock() for _ in config.belt_ids]
        self.error = ""
        self._belt = [0.0] * len(config.belt_ids)

    async def open_hardware(self) -> None:
        """The belt drives, set up (the simulator's storage overrides this)."""
        c = self.config
        self.bus = await shared.acquire(
            c.port, [ServoSpec(i, ct.L42_10_S300_R) for i in c.belt_ids], c.baudrate
        )
        self.belts = BeltDrives(self.bus, c.belt_ids, c.metres_per_rev, speed_m_s=c.speed)
        await self.belts.setup()

    async def setup(self) -> None:
        c = self.config
        await self.open_hardware()
        assert self.belts is not None
        for b in range(self.layout.bins):  # every bin must be reachable, or the config is wrong
            for k, dxl_id in enumerate(c.belt_ids):
                lo, hi = self.belts.travel(dxl_id)
                if not lo <= self.layout.belt_position(k, b) <= hi:
                    raise ConfigError(
                        f"services.storage: bin {b} of compartment {k} needs belt "
                        f"{self.layout.belt_position(k, b):.3f} m, outside {lo:.3f}..{hi:.3f} m"
                    )
        self.state_pub = self.node.publisher(self.node.key(self.name, "state"), StorageState)
        self.node.serve(
            self.node.key(self.name, "rpc", "move_compartment"), MoveCompartment, self.move
        )
        self.node.serve(self.node.key(self.name, "rpc", "state"), Empty, self.state_rpc)

    def state(self) -> StorageState:
        return StorageState(
            positions=[
                self.layout.bin_in_reach(k, m, self.config.tolerance)
                for k, m in enumerate(self._belt)
            ],
            belt=list(self._belt),
            error=self.error,
        )

    async def state_rpc(self, _: Empty) -> StorageState:
        return self.state()

    async def move(self, req: MoveCompartment) -> StorageState:
        self.layout.check(req.compartment, req.bin)  # ValueError -> the caller's RemoteError
        assert self.belts is not None
        k, c = req.compartment, self.config
        dxl_id = c.belt_ids[k]
        target = self.layout.belt_position(k, req.bin)
        async with self._locks[k]:
            try:
                start = await self.belts.position(dxl_id)
                await self.belts.move_to(dxl_id, target)
                timeout = abs(target - start) / c.speed + c.timeout_margin
                t0 = self.node.clock.now()
                while True:
                    here = await self.belts.position(dxl_id)
                    self._belt[k] = here
                    if abs(here - target) <= c.tolerance:
                        break
                    if self.node.clock.now() - t0 > timeout:
                        raise DeviceError(
                            f"storage: compartment {k} stuck at {here:.3f} m, "
                            f"target {target:.3f} m after {timeout:.1f} s"
                        )
                    await self.node.clock.sleep(0.02)
            except HardwareError as e:
                self.error = str(e)
                with contextlib.suppress(DynamixelError):
                    rad_s = c.speed / c.metres_per_rev * 2 * math.pi
                    await self.bus.recover(dxl_id, rad_s)
                raise
            self.error = ""
            return self.state()

    async def run(self) -> None:
        assert self.belts is not None
        async for _ in self.node.clock.every(1.0 / self.config.state_hz):
            try:
                pos = await self.belts.positions()
                self._belt = [pos[i] for i in self.config.belt_ids]
            except DynamixelError as e:
                self.error = str(e)
            self.state_pub.put(self.state())

    async def shutdown(self) -> None:
        if self.bus is not None:
            await shared.release(self.bus)
            self.bus = None
