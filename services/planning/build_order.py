"""Exact optimal build order: fewest stands |S| first, then the shortest drive d_S.

The paper enumerates stand sequences with backtracking (7.5 s mean). Here the search runs
over what is built, not over sequences: within a layer bricks go left to right, so the built
state is a vector of per-layer prefix counts, and what a stand adds depends only on that
vector. Breadth-first by number of stands, a state first reached with j stands is dead at any
later level (the same continuation finishes sooner from the earlier copy), and within one
level only the shortest drive to each (state, last stand) pair matters. That is exact for
sequences over the candidate stands, revisits allowed (a stand is a place, and driving back
to it is allowed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.vocab import BrickType

from .errors import PlanningError
from .wall import Wall, closure, closure_many


@dataclass(frozen=True, slots=True)
class PlacedBrick:
    layer: int  # 0 = bottom
    index: int  # 0 = leftmost
    kind: BrickType


@dataclass(frozen=True, slots=True)
class Stand:
    x: float
    bricks: tuple[PlacedBrick, ...]  # in the order to place them


@dataclass(frozen=True, slots=True)
class BuildPlan:
    method: str  # "optimal" or "greedy"
    stands: tuple[Stand, ...]

    @property
    def n_stands(self) -> int:
        return len(self.stands)

    @property
    def distance(self) -> float:
        xs = [s.x for s in self.stands]
        return float(sum(abs(b - a) for a, b in zip(xs, xs[1:], strict=False)))

    @property
    def order(self) -> tuple[PlacedBrick, ...]:
        return tuple(b for s in self.stands for b in s.bricks)


def plan_from_sequence(wall: Wall, method: str, seq: list[int]) -> BuildPlan:
    """Replay a sequence of stand indices into per-stand brick lists (bottom layer first:
    a brick needs only the layer below and its left neighbour, so that order is valid)."""
    counts = tuple(0 for _ in wall.bricks)
    stands = []
    for s in seq:
        after = closure(wall, counts, s)
        placed = tuple(
            PlacedBrick(k, i, wall.bricks[k][i].kind)
            for k in range(wall.n_layers)
            for i in range(counts[k], after[k])
        )
        stands.append(Stand(float(wall.stands[s]), placed))
        counts = after
    if counts != wall.full:
        raise PlanningError("stand sequence does not build the whole wall")
    return BuildPlan(method, tuple(stands))


def _encode(states: np.ndarray, base: int) -> np.ndarray:
    weights = base ** np.arange(states.shape[-1], dtype=np.int64)
    return states @ weights


def optimal_sequence(wall: Wall) -> list[int]:
    """Stand indices of an optimal sequence (min |S|, then min d_S)."""
    n_layers, base = wall.n_layers, wall.per_layer + 1
    x = wall.stands
    n_stands = len(x)
    seen = np.zeros(base**n_layers, dtype=bool)
    full_code = int(_encode(np.array(wall.full, dtype=np.int64), base))
    seen[0] = True
    # One level = every (state, last stand) reached with exactly `level` stands, as entries.
    states = np.zeros((1, n_layers), dtype=np.int64)  # distinct states of this level
    e_state = np.zeros(1, dtype=np.int64)  # per entry: row in `states`
    e_last = np.full(1, -1, dtype=np.int64)  # per entry: last stand (-1 before the first)
    e_dist = np.zeros(1)
    parents: list[np.ndarray] = []  # per level: entry -> parent entry of the level before
    lasts: list[np.ndarray] = []
    for _ in range(wall.n_layers * wall.per_layer):
        codes = _encode(closure_many(wall, states), base)  # (U, S)
        ent, stand = np.nonzero(~seen[codes][e_state])
        if ent.size == 0:
            break
        # The first stand is free to choose: d_S starts counting at the second.
        step = np.where(e_last[ent] < 0, 0.0, np.abs(x[stand] - x[e_last[ent]]))
        dist = e_dist[ent] + step
        code = codes[e_state[ent], stand]
        key = code * n_stands + stand
        order = np.lexsort((dist, key))
        first = np.ones(order.size, dtype=bool)
        first[1:] = key[order][1:] != key[order][:-1]
        keep = order[first]  # the shortest drive to each (state, last stand)
        code_k, stand_k, dist_k = code[keep], stand[keep], dist[keep]
        parents.append(ent[keep])
        lasts.append(stand_k)
        done = np.nonzero(code_k == full_code)[0]
        if done.size:
            best = int(done[np.argmin(dist_k[done])])
            seq = []
            for lvl in range(len(parents) - 1, -1, -1):
                seq.append(int(lasts[lvl][best]))
                best = int(parents[lvl][best])
            return seq[::-1]
        uniq, inverse = np.unique(code_k, return_inverse=True)
        seen[uniq] = True
        states = _decode(uniq, base, n_layers)
        e_state, e_last, e_dist = inverse.reshape(-1), stand_k, dist_k
    raise PlanningError("no stand sequence builds the whole wall with this reach")


def _decode(codes: np.ndarray, base: int, n_layers: int) -> np.ndarray:
    return (codes[:, None] // (base ** np.arange(n_layers, dtype=np.int64))) % base


def optimal_plan(wall: Wall) -> BuildPlan:
    return plan_from_sequence(wall, "optimal", optimal_sequence(wall))
