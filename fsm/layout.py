"""What the UGV machine knows before it looks: the pile's nominal layout, and the planner's
reply turned into wall slots, stands and storage bins (pure; plain dicts, so they persist).

Pile poses are in the pile frame (X along the long axis, the bricks lying along X), wall
poses in the marker frame (`services.vocab`: origin at the L's inner corner, x along the
R/G/B arm, y along the orange arm), both [x, y, z, yaw].
"""

from __future__ import annotations

import math
from typing import Any

import msgspec

from services.planning.messages import PlanReply
from services.vocab import BRICK_HEIGHT, BRICK_LENGTH, UGV_WALL_CENTRE_OFFSET, BrickType

BINS_PER_COMPARTMENT = 5


class PileRow(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    type: str  # R/G/B/O
    count: int
    pitch: float = 0.4  # m between brick centres across the row


def default_rows() -> list[PileRow]:
    """The MBZIRC UGV pile: 10 orange, 5 blue, 10 green, 20 red, in rows along the pile's X."""
    return [PileRow(type=t, count=n) for t, n in (("O", 10), ("B", 5), ("G", 10), ("R", 10), ("R", 10))]  # fmt: skip


def pile_layout(rows: list[PileRow], row_gap: float) -> list[dict[str, Any]]:
    """Nominal bricks of the pile: `{"id": "P<row>.<k>", "type", "rel"}` in the pile frame."""
    lengths = [BRICK_LENGTH[BrickType(r.type)] for r in rows]
    x = -0.5 * (sum(lengths) + row_gap * (len(rows) - 1))
    out = []
    for i, (row, length) in enumerate(zip(rows, lengths, strict=True)):
        cx = x + 0.5 * length
        for k in range(row.count):
            cy = (k - 0.5 * (row.count - 1)) * row.pitch
            out.append({"id": f"P{i + 1}.{k + 1}", "type": row.type,
                        "rel": [round(cx, 4), round(cy, 4), 0.5 * BRICK_HEIGHT, 0.0]})  # fmt: skip
        x += length + row_gap
    return out


def _bins(storage: Any) -> dict[str, int]:
    """Brick id -> storage bin 0..14 (compartment * 5 + the compartment's bin)."""
    return {brick: b.compartment * BINS_PER_COMPARTMENT + b.slot
            for b in storage.bins for brick in b.stack_bottom_first}  # fmt: skip


def segment_plan(reply: PlanReply, segment: str, stand_distance: float) -> dict[str, Any]:
    """One segment of the planner's reply as the machine uses it.

    `slots`: id -> {slot, type, rel (marker frame), bin}; `loading`: slot ids in the order
    the storage plan loads them (each bin is a stack: the brick built last goes in first);
    `stands`: [{rel: [x, y, yaw] of the base in the marker frame, slots: build order}].
    The base stands `stand_distance` from the wall's centre line, facing it.
    """
    c = UGV_WALL_CENTRE_OFFSET
    slots: dict[str, dict[str, Any]] = {}
    stands = []
    if segment == "orange":
        plan, bins = reply.orange, _bins(reply.orange.storage)
        for st in plan.per_stand:
            for bid in st.bricks:  # O<stack>.<layer>, layer 1 at the bottom
                layer = int(bid.split(".")[1])
                slots[bid] = {"slot": bid, "type": "O", "bin": bins[bid],
                              "rel": [c, st.x, (layer - 0.5) * BRICK_HEIGHT, math.pi / 2]}  # fmt: skip
            stands.append({"rel": [c - stand_distance, st.x, 0.0], "slots": list(st.bricks)})
        loading = [s.brick for s in plan.storage.loading_order]
    elif segment == "colour":
        bins = _bins(reply.storage)
        for st in reply.per_stand:
            for b in st.bricks:
                slots[b.id] = {"slot": b.id, "type": b.kind, "bin": bins[b.id],
                               "rel": [b.x, c, (b.layer - 0.5) * BRICK_HEIGHT, 0.0]}  # fmt: skip
            stands.append({"rel": [st.x, c - stand_distance, math.pi / 2],
                           "slots": [b.id for b in st.bricks]})  # fmt: skip
        loading = [s.brick for s in reply.storage.loading_order]
    else:
        raise ValueError(f"unknown wall segment {segment!r} (orange or colour)")
    return {"segment": segment, "slots": slots, "loading": loading, "stands": stands}
