"""The orange segment: two stacks of five 1.8 m bricks, each built from one fixed stand."""

from __future__ import annotations

from dataclasses import dataclass

from services.vocab import BRICK_LENGTH, BrickType

from .config import PlannerConfig, in_reach
from .errors import PlanningError

STACKS = 2
STACK_HEIGHT = 5


@dataclass(frozen=True, slots=True)
class OrangeStand:
    x: float  # the stand, metres along the orange segment from its left end
    stack: int  # 0 = left stack
    layers: tuple[int, ...]  # bottom first; placement order at this stand


@dataclass(frozen=True, slots=True)
class OrangePlan:
    stands: tuple[OrangeStand, ...]
    stack_centres: tuple[float, ...]

    @property
    def distance(self) -> float:
        return abs(self.stands[1].x - self.stands[0].x)

    @property
    def n_bricks(self) -> int:
        return sum(len(s.layers) for s in self.stands)


def plan_orange(config: PlannerConfig | None = None) -> OrangePlan:
    """Stand in front of each stack's centre and build it bottom up, left stack first."""
    cfg = config or PlannerConfig()
    length = BRICK_LENGTH[BrickType.ORANGE]
    centres = tuple(0.5 * length + s * (length + cfg.orange_gap) for s in range(STACKS))
    stands = []
    for s, c in enumerate(centres):
        if not in_reach(c, c, cfg):
            raise PlanningError(f"orange stack {s + 1} is out of reach of its own stand")
        stands.append(OrangeStand(c, s, tuple(range(STACK_HEIGHT))))
    return OrangePlan(tuple(stands), centres)
