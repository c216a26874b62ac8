"""The actuators' side of the world service: its RPCs and its ground truth."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np

from runtime import Message, RpcTimeout, ServiceError
from services.sim import messages as m
from services.sim.service import SIM_ROBOT

from .contact import BrickBox, boxes_from_truth

CALL_TIMEOUT = 2.0  # s wall per world RPC (it answers at once; a slow loop needs margin)


class WorldLink:
    """One actuator's connection to the world: commands out, a snapshot of the bricks back."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.bricks: list[BrickBox] = []
        self.robots: dict[str, np.ndarray] = {}
        self.holders: dict[str, str] = {}  # holder -> id of the brick it holds ("" = none)

    def _key(self, stream: str) -> str:
        return self.node.key(stream, robot=SIM_ROBOT)

    async def _call(self, stream: str, req: Message, resp: type) -> Any:
        reply = await self.node.call(self._key(stream), req, resp, timeout=CALL_TIMEOUT)
        # Python 3.11's wait_for (inside Node.call) loses a cancel that lands as the reply
        # does; the loops that call the world every tick would then never end. Re-raise it.
        task = asyncio.current_task()
        if task is not None and task.cancelling():
            raise asyncio.CancelledError
        return reply

    async def wait(self, timeout: float = 15.0) -> None:
        """Wait until the world answers (it may start after us); ServiceError if it never does."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while True:
            try:
                await self.refresh()
                return
            except RpcTimeout:
                if loop.time() > end:
                    raise ServiceError(
                        f"sim actuators: no world service answers on {self._key(m.RPC_TRUTH)} "
                        f"within {timeout:g} s (is `world` in the config?)"
                    ) from None
                await asyncio.sleep(0.1)

    async def refresh(self) -> None:
        """Fetch the ground truth now (after a grasp or release the bricks have moved)."""
        truth = await self._call(m.RPC_TRUTH, m.ScoreRequest(), m.WorldTruth)
        self.bricks = boxes_from_truth(truth)
        self.robots = {r.name: m.from_pose(r.pose) for r in truth.robots}
        self.holders = {h.name: h.brick for h in truth.holders}

    def robot(self, name: str) -> np.ndarray:
        if name not in self.robots:
            raise ServiceError(f"sim actuators: the world has no robot {name!r}")
        return self.robots[name]

    async def set_robot_pose(self, robot: str, T_world_robot: np.ndarray) -> m.WorldReply:
        self.robots[robot] = T_world_robot
        return await self._call(
            m.RPC_SET_ROBOT_POSE,
            m.SetRobotPose(robot=robot, pose=m.to_pose(T_world_robot)),
            m.WorldReply,
        )

    async def set_tcp(
        self, holder: str, T_armbase_tcp: np.ndarray, magnet: bool | None = None
    ) -> m.WorldReply:
        req = m.SetTcp(holder=holder, pose=m.to_pose(T_armbase_tcp), magnet=magnet)
        reply = await self._call(m.RPC_SET_TCP, req, m.WorldReply)
        self.holders[holder] = reply.holding
        return reply

    async def set_uav(
        self, T_world_body: np.ndarray, gripper: bool | None = None, plate_lift: float = 0.0
    ) -> m.WorldReply:
        self.robots["uav"] = T_world_body
        req = m.SetUav(pose=m.to_pose(T_world_body), gripper=gripper, plate_lift=plate_lift)
        reply = await self._call(m.RPC_SET_UAV, req, m.WorldReply)
        self.holders["uav_gripper"] = reply.holding
        return reply
