"""A deliberately naive reference for the build-order rules, independent of the prefix-count
search: bricks are a set, the four rules are checked geometrically, and stand sequences are
enumerated exhaustively (revisits allowed).

The only pruning is sound: a stand that builds nothing can be dropped from any sequence
without raising |S| or, by the triangle inequality, d_S; and a partial sequence whose drive
already exceeds the best complete one of the same length cannot win.
"""

from __future__ import annotations

from services.planning.blueprint import Blueprint
from services.planning.config import PlannerConfig, in_reach
from services.planning.wall import Brick, layout

EPS = 1e-9


def bricks_of(bp: Blueprint, cfg: PlannerConfig) -> list[Brick]:
    return [b for row in layout(bp, cfg.gap) for b in row]


def stands_of(bricks: list[Brick], cfg: PlannerConfig) -> list[float]:
    return sorted({round(b.centre + cfg.stand_offset, 9) for b in bricks})


def supported(b: Brick, built: frozenset[Brick], bricks: list[Brick]) -> bool:
    if b.layer == 0:
        return True
    below = [
        c
        for c in bricks
        if c.layer == b.layer - 1 and max(b.x_left, c.x_left) < min(b.x_right, c.x_right) - EPS
    ]
    return bool(below) and all(c in built for c in below)


def left_built(b: Brick, built: frozenset[Brick], bricks: list[Brick]) -> bool:
    return b.index == 0 or any(c.layer == b.layer and c.index == b.index - 1 for c in built)


def build_at(
    p: float, built: frozenset[Brick], bricks: list[Brick], cfg: PlannerConfig
) -> frozenset[Brick]:
    """Build every brick that meets the paper's four criteria, until none does."""
    cur = set(built)
    changed = True
    while changed:
        changed = False
        frozen = frozenset(cur)
        for b in bricks:
            if (
                b not in cur
                and in_reach(p, b.centre, cfg)
                and supported(b, frozen, bricks)
                and left_built(b, frozen, bricks)
            ):
                cur.add(b)
                changed = True
                frozen = frozenset(cur)
    return frozenset(cur)


def _dfs(
    ctx: tuple, built: frozenset[Brick], last: float | None, d: float, depth: int, best: list
) -> None:
    bricks, stands, everything, cfg, length, used = ctx
    if built == everything:
        best[0] = min(best[0], d)
        return
    if depth == length:
        return
    for p in stands:
        step = 0.0 if last is None else abs(p - last)
        if d + step > best[0] + EPS:
            continue
        if used is not None and p in used:
            continue
        after = build_at(p, built, bricks, cfg)
        if after != built:
            if used is not None:
                used.add(p)
            _dfs(ctx, after, p, d + step, depth + 1, best)
            if used is not None:
                used.discard(p)


def exhaustive(
    bp: Blueprint, cfg: PlannerConfig, max_len: int = 12, revisit: bool = True
) -> tuple[int, float] | None:
    """(min |S|, min d_S among sequences of that length), by enumerating sequences;
    with revisit=False each stand may be used once (None if no such sequence exists)."""
    bricks = bricks_of(bp, cfg)
    stands = stands_of(bricks, cfg)
    everything = frozenset(bricks)
    for length in range(1, max_len + 1):
        best = [float("inf")]
        used = None if revisit else set()
        _dfs((bricks, stands, everything, cfg, length, used), frozenset(), None, 0.0, 0, best)
        if best[0] < float("inf"):
            return length, best[0]
    if revisit:
        raise AssertionError("no sequence found")
    return None


def replay(bp: Blueprint, cfg: PlannerConfig, xs: list[float]) -> list[set[tuple[int, int]]]:
    """Bricks (layer, index) the reference builds at each stand of a given sequence."""
    bricks = bricks_of(bp, cfg)
    built: frozenset[Brick] = frozenset()
    out = []
    for p in xs:
        after = build_at(p, built, bricks, cfg)
        out.append({(b.layer, b.index) for b in after - built})
        built = after
    return out
