"""The planning service: `bw/<robot>/planning/rpc/plan` answers a blueprint with a wall plan.

The work is the pure core in this package; this file only decodes, calls and encodes.
"""

from __future__ import annotations

import asyncio

import msgspec

from runtime import Node, Service

from .blueprint import parse_blueprint
from .config import PlannerConfig
from .messages import PlanReply, PlanRequest
from .plan import plan_wall, to_dict


class PlanningConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    gap: float = 0.0  # between neighbouring bricks, m
    reach: float = 0.675  # t_x: stand offset and reach half-width, m
    orange_gap: float = 0.0  # between the two orange stacks, m


def plan_reply(req: PlanRequest, config: PlanningConfig) -> PlanReply:
    """Plan one request (raises BlueprintError / PlanningError for the caller to see)."""
    bp = parse_blueprint(req.blueprint, req.source)
    cfg = PlannerConfig(
        gap=config.gap, reach=config.reach, stand_offset=config.reach, orange_gap=config.orange_gap
    )
    return msgspec.convert(to_dict(plan_wall(bp, cfg, greedy=req.greedy)), PlanReply)


class PlanningService(Service):
    name = "planning"
    Config = PlanningConfig

    def __init__(self, node: Node, config: PlanningConfig) -> None:
        super().__init__(node, config)
        self.key = node.key("planning/rpc/plan")

    async def setup(self) -> None:
        self.node.serve(self.key, PlanRequest, self._plan)
        self.log.info(f"serving {self.key}")

    async def _plan(self, req: PlanRequest) -> PlanReply:
        # A few milliseconds of numpy: off the event loop so other RPCs are not held up.
        return await asyncio.to_thread(plan_reply, req, self.config)
