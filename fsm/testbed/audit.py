"""Check a mission store against a world's ground truth: no brick lost, duplicated or placed twice."""

from __future__ import annotations

from collections import Counter
from typing import Any

from fsm.bricks import Brick, Status


def expected_status(loc: str) -> tuple[set[str], Any]:
    """Truth location -> the store statuses that agree with it, and the bin/slot to match."""
    kind, _, where = loc.partition(":")
    if kind == "pile":
        return {Status.IN_PILE, Status.UNUSABLE}, None
    if kind == "bin":
        return {Status.IN_STORAGE}, int(where)
    if kind == "wall":
        return {Status.PLACED}, where
    if kind == "held":
        return {Status.HELD}, None
    return {Status.DROPPED}, None


def audit(truth: dict[str, Any], bricks: list[Brick]) -> dict[str, Any]:
    by_key: dict[str, list[Brick]] = {}
    for b in bricks:
        by_key.setdefault(b.key, []).append(b)
    unknown = [k for k in by_key if k not in truth["bricks"]]
    duplicated = sum(len(v) - 1 for v in by_key.values()) + len(unknown)
    where = Counter((b.status, b.bin, b.level) for b in bricks if b.status == Status.IN_STORAGE)
    duplicated += sum(n - 1 for n in where.values())
    lost: list[str] = []
    for key, tb in truth["bricks"].items():
        mine = by_key.get(key)
        if not mine:
            if tb["loc"] != "pile":  # the store never heard of a brick that was moved
                lost.append(f"{key}: truth {tb['loc']}, store has no record")
            continue
        ok, at = expected_status(tb["loc"])
        b = mine[0]
        if b.status not in ok or (at is not None and at not in (b.bin, b.slot)):
            lost.append(f"{key}: truth {tb['loc']}, store {b.status} bin={b.bin} slot={b.slot}")
    placed = Counter(b.slot for b in bricks if b.status == Status.PLACED)
    placed_twice = truth.get("placed_twice", 0) + sum(n - 1 for n in placed.values())
    complete = bool(truth["slots"]) and all(s in truth["wall"] for s in truth["slots"])
    return {"bricks_lost": len(lost), "bricks_duplicated": duplicated, "bricks_placed_twice": placed_twice,
            "wall_complete": complete, "problems": lost[:10]}  # fmt: skip
