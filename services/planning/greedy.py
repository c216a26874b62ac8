"""The paper's greedy baseline: from what is built, go to the stand that builds the most.

Ties (the paper does not say) go to the stand nearest the current one, then the leftmost.
"""

from __future__ import annotations

from .build_order import BuildPlan, plan_from_sequence
from .errors import PlanningError
from .wall import Wall, closure


def greedy_sequence(wall: Wall) -> list[int]:
    counts = tuple(0 for _ in wall.bricks)
    seq: list[int] = []
    while counts != wall.full:
        best, best_key = -1, None
        for s in range(len(wall.stands)):
            gain = sum(closure(wall, counts, s)) - sum(counts)
            if gain == 0:
                continue
            drive = abs(wall.stands[s] - wall.stands[seq[-1]]) if seq else 0.0
            key = (-gain, drive, s)
            if best_key is None or key < best_key:
                best, best_key = s, key
        if best < 0:
            raise PlanningError("no stand builds anything more with this reach")
        seq.append(best)
        counts = closure(wall, counts, best)
    return seq


def greedy_plan(wall: Wall) -> BuildPlan:
    return plan_from_sequence(wall, "greedy", greedy_sequence(wall))
