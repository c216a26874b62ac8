"""The UGV storage in the simulated world: the real `StorageService` (layout, checks, keys,
arrival and timeout logic) over stand-in belt drives that travel at the configured speed on
the node's clock, within the L42-10-S300-R's position limits as the real belts are.

The world's storage bins (`WorldConfig.storage_bins`, in the base frame, one per compartment)
stand where each compartment's bin in reach is; a brick released above one is stored there
and rides along with the base. The world has no command that slides a compartment yet (it
would shift a compartment's bin and its stored bricks along the belt axis by the belt
travel), so for now the stored bricks stay at the reach point when a belt moves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from drivers.dynamixel import control_table as ct
from drivers.dynamixel.errors import OutOfRange
from runtime import Node
from services.ugv_storage.service import StorageConfig, StorageService

from .elapsed import Elapsed
from .hosted import on_robot


class SimBelts:
    """The calls `StorageService` makes on `BeltDrives`, with belts moving at `speed`."""

    def __init__(
        self,
        now: Callable[[], float],
        ids: Sequence[int],
        metres_per_rev: float,
        speed: float,
        model: ct.Model = ct.L42_10_S300_R,
    ) -> None:
        self._elapsed = Elapsed(now)
        self.ids = tuple(ids)
        self.speed = speed
        self.lo = model.min_position / model.pulses_per_rev * metres_per_rev
        self.hi = model.max_position / model.pulses_per_rev * metres_per_rev
        self.pos = {i: 0.0 for i in self.ids}
        self.goal = dict(self.pos)

    def _advance(self) -> None:
        dt = self._elapsed()
        step = self.speed * dt
        for i in self.ids:
            err = self.goal[i] - self.pos[i]
            self.pos[i] += max(-step, min(step, err))

    def travel(self, dxl_id: int) -> tuple[float, float]:
        return self.lo, self.hi

    async def setup(self) -> None:
        self._advance()

    async def move_to(self, dxl_id: int, metres: float) -> None:
        if not (math.isfinite(metres) and self.lo <= metres <= self.hi):
            raise OutOfRange(
                "sim", dxl_id, f"belt position {metres} m outside {self.lo:.3f}..{self.hi:.3f} m"
            )
        self._advance()
        self.goal[dxl_id] = metres

    async def position(self, dxl_id: int) -> float:
        self._advance()
        return self.pos[dxl_id]

    async def positions(self) -> dict[int, float]:
        self._advance()
        return dict(self.pos)


class SimStorageConfig(StorageConfig, kw_only=True, forbid_unknown_fields=True):
    port: str = "sim"
    robot: str = ""  # key robot ("" = the node's)


class SimStorageService(StorageService):
    """`StorageService` on simulated belts: `bw/<robot>/storage/...`."""

    Config = SimStorageConfig

    def __init__(self, node: Node, config: SimStorageConfig) -> None:
        super().__init__(on_robot(node, config.robot), config)

    async def open_hardware(self) -> None:
        c = self.config
        self.belts = SimBelts(self.node.clock.now, c.belt_ids, c.metres_per_rev, c.speed)  # type: ignore[assignment]
        await self.belts.setup()
