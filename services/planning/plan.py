"""One call that plans a whole UGV wall: build order, storage, and the orange segment."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from services.vocab import BrickType

from .blueprint import Blueprint
from .build_order import BuildPlan, optimal_plan
from .config import PlannerConfig
from .greedy import greedy_plan
from .orange import STACK_HEIGHT, STACKS, OrangePlan, plan_orange
from .storage import StoragePlan, lower_bound, plan_storage
from .wall import Wall, build_wall


@dataclass(frozen=True, slots=True)
class WallPlan:
    blueprint: Blueprint
    config: PlannerConfig
    wall: Wall
    build: BuildPlan
    storage: StoragePlan  # the colour segment's trip
    storage_bound: int
    orange: OrangePlan
    orange_storage: StoragePlan


def plan_wall(
    blueprint: Blueprint, config: PlannerConfig | None = None, *, greedy: bool = False
) -> WallPlan:
    cfg = config or PlannerConfig()
    wall = build_wall(blueprint, cfg)
    build = greedy_plan(wall) if greedy else optimal_plan(wall)
    kinds = [b.kind for b in build.order]
    orange_kinds = [BrickType.ORANGE] * (STACKS * STACK_HEIGHT)
    return WallPlan(
        blueprint,
        cfg,
        wall,
        build,
        plan_storage(kinds),
        lower_bound(kinds),
        plan_orange(cfg),
        plan_storage(orange_kinds),
    )


def _storage_dict(s: StoragePlan, order_ids: list[str]) -> dict[str, Any]:
    return {
        "moves": s.moves,
        "loading_moves": s.loading_moves,
        "unloading_moves": s.unloading_moves,
        "bins": [
            {
                "compartment": b.compartment,
                "slot": b.slot,
                "kind": b.kind.value,
                "stack_bottom_first": [order_ids[i] for i in b.bricks],
            }
            for b in s.bins
        ],
        "loading_order": [
            {"brick": order_ids[i], "compartment": c, "slot": sl} for i, c, sl in s.loading
        ],
        "take_from": [{"compartment": c, "slot": sl} for c, sl in s.taking],
    }


def brick_id(layer: int, index: int) -> str:
    """`L<layer>.<position>`, both counted from 1, layer 1 at the bottom."""
    return f"L{layer + 1}.{index + 1}"


def to_dict(plan: WallPlan) -> dict[str, Any]:
    """The JSON form of `brickwork plan --json` and of the RPC reply."""
    b = plan.build
    colour_ids = [brick_id(p.layer, p.index) for p in b.order]
    orange_ids = [f"O{s.stack + 1}.{lay + 1}" for s in plan.orange.stands for lay in s.layers]
    order = 0
    per_stand = []
    for s in b.stands:
        bricks = []
        for p in s.bricks:
            order += 1
            bricks.append(
                {
                    "order": order,
                    "id": brick_id(p.layer, p.index),
                    "layer": p.layer + 1,
                    "position": p.index + 1,
                    "kind": p.kind.value,
                    "x": round(plan.wall.bricks[p.layer][p.index].centre, 6),
                }
            )
        per_stand.append({"x": round(s.x, 6), "bricks": bricks})
    return {
        "method": b.method,
        "blueprint": plan.blueprint.to_text().splitlines(),
        "stands": [round(s.x, 6) for s in b.stands],
        "B": b.n_stands,
        "d": round(b.distance, 6),
        "storage_moves": plan.storage.moves,
        "storage_moves_lower_bound": plan.storage_bound,
        "per_stand": per_stand,
        "storage": _storage_dict(plan.storage, colour_ids),
        "orange": {
            "stands": [round(s.x, 6) for s in plan.orange.stands],
            "d": round(plan.orange.distance, 6),
            "per_stand": [
                {"x": round(s.x, 6), "bricks": [f"O{s.stack + 1}.{lay + 1}" for lay in s.layers]}
                for s in plan.orange.stands
            ],
            "storage_moves": plan.orange_storage.moves,
            "storage": _storage_dict(plan.orange_storage, orange_ids),
        },
        "config": {
            "gap": plan.config.gap,
            "stand_offset": plan.config.stand_offset,
            "reach": plan.config.reach,
        },
    }


def to_text(plan: WallPlan) -> str:
    """The human-readable form `brickwork plan` prints."""
    b = plan.build
    lines = [f"build order ({b.method}): |S| = {b.n_stands}, d_S = {b.distance:.3f} m"]
    order = 0
    for j, s in enumerate(b.stands, start=1):
        names = []
        for p in s.bricks:
            order += 1
            names.append(f"{order}:{p.kind.value}@{brick_id(p.layer, p.index)}")
        lines.append(
            f"  stand {j}  x = {s.x:6.3f} m  {len(s.bricks):2d} bricks  " + " ".join(names)
        )
    st = plan.storage
    lines.append(
        f"storage (colour trip): {st.moves} compartment moves "
        f"({st.loading_moves} loading + {st.unloading_moves} unloading; "
        f"lower bound {plan.storage_bound})"
    )
    ids = [brick_id(p.layer, p.index) for p in b.order]
    for bn in st.bins:
        stack = " ".join(ids[i] for i in bn.bricks)
        lines.append(
            f"  compartment {bn.compartment + 1} slot {bn.slot + 1}: {bn.kind.value} "
            f"bottom->top {stack}"
        )
    load = " ".join(f"{ids[i]}>{c + 1}.{sl + 1}" for i, c, sl in st.loading)
    lines.append(f"  loading order at the pile (brick>compartment.slot): {load}")
    o = plan.orange
    lines.append(
        f"orange segment: {len(o.stands)} stands at "
        + ", ".join(f"x = {s.x:.3f} m" for s in o.stands)
        + f" (d = {o.distance:.3f} m), {o.n_bricks} bricks; "
        f"storage {plan.orange_storage.moves} compartment moves"
    )
    for s in o.stands:
        lines.append(
            f"  stack {s.stack + 1}: layers 1..{len(s.layers)} bottom up from x = {s.x:.3f} m"
        )
    return "\n".join(lines)
