"""RPC messages of the planning service: a blueprint in, the whole wall plan out."""

from __future__ import annotations

from runtime import Message


class PlanRequest(Message):
    __schema__ = "bw.ugv.planning.PlanRequest"
    blueprint: str  # the competition text form, one line per layer, top layer first
    source: str = "<rpc>"  # names the blueprint in error messages
    greedy: bool = False


class PlacedBrickMsg(Message):
    __schema__ = "bw.ugv.planning.PlacedBrick"
    order: int  # 1 = placed first
    id: str  # L<layer>.<position>, from 1, layer 1 at the bottom
    layer: int
    position: int
    kind: str  # R, G, B
    x: float  # brick centre along the wall from its left end, m


class StandMsg(Message):
    __schema__ = "bw.ugv.planning.Stand"
    x: float
    bricks: list[PlacedBrickMsg]


class BinMsg(Message):
    __schema__ = "bw.ugv.planning.Bin"
    compartment: int
    slot: int
    kind: str
    stack_bottom_first: list[str]


class LoadStepMsg(Message):
    __schema__ = "bw.ugv.planning.LoadStep"
    brick: str
    compartment: int
    slot: int


class BinRefMsg(Message):
    __schema__ = "bw.ugv.planning.BinRef"
    compartment: int
    slot: int


class StoragePlanMsg(Message):
    __schema__ = "bw.ugv.planning.StoragePlan"
    moves: int
    loading_moves: int
    unloading_moves: int
    bins: list[BinMsg]
    loading_order: list[LoadStepMsg]
    take_from: list[BinRefMsg]  # per placement, in build order


class OrangeStandMsg(Message):
    __schema__ = "bw.ugv.planning.OrangeStand"
    x: float
    bricks: list[str]


class OrangePlanMsg(Message):
    __schema__ = "bw.ugv.planning.OrangePlan"
    stands: list[float]
    d: float
    per_stand: list[OrangeStandMsg]
    storage_moves: int
    storage: StoragePlanMsg


class PlanReply(Message):
    __schema__ = "bw.ugv.planning.PlanReply"
    method: str
    blueprint: list[str]
    stands: list[float]
    B: int
    d: float
    storage_moves: int
    storage_moves_lower_bound: int
    per_stand: list[StandMsg]
    storage: StoragePlanMsg
    orange: OrangePlanMsg
