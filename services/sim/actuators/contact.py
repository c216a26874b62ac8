"""Where a gripper plate meets a brick (pure): brick boxes from the ground truth, the highest
top face under a point, how far a straight plate path may go before it touches one, and how
far the UAV's compliant plate is pushed up its rods."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.sim import messages as m
from services.vocab import BRICK_HEIGHT, BRICK_WIDTH, BrickType

TOUCH = 2e-3  # m: a plate this close above a top face presses the contact switch


@dataclass(frozen=True)
class BrickBox:
    id: str
    type: BrickType
    T: np.ndarray  # 4x4 T_world_brick
    held: bool

    @property
    def top(self) -> float:
        return float(self.T[2, 3] + 0.5 * BRICK_HEIGHT)

    def covers(self, xy: np.ndarray) -> bool:
        """Is the world point xy over the brick's top face (level bricks)?"""
        d = np.asarray(xy, float) - self.T[:2, 3]
        u, v = self.T[:2, 0], self.T[:2, 1]
        return (
            abs(float(d @ u)) <= 0.5 * self.type.length and abs(float(d @ v)) <= 0.5 * BRICK_WIDTH
        )


def boxes_from_truth(truth: m.WorldTruth) -> list[BrickBox]:
    return [
        BrickBox(b.id, BrickType(b.type), m.from_pose(b.pose), b.status == "held")
        for b in truth.bricks
    ]


def top_under(bricks: list[BrickBox], xy: np.ndarray, skip: str = "") -> BrickBox | None:
    """The brick with the highest top face under xy (held bricks and `skip` left out)."""
    best = None
    for b in bricks:
        if b.held or b.id == skip or not b.covers(xy):
            continue
        if best is None or b.top > best.top:
            best = b
    return best


def plate_lift(face: float | None, altitude: float, travel: float) -> float:
    """How far the UAV's plate is pushed up its telescopic rods (0..`travel`, m) with the
    vehicle's reference (the plate, rods extended) at `altitude` over a contact `face` (the
    top face under it, or what a held brick's bottom rests on; None: nothing to press)."""
    if face is None:
        return 0.0
    return min(max(face - altitude, 0.0), travel)


def first_touch(bricks: list[BrickBox], p0: np.ndarray, p1: np.ndarray) -> tuple[float, str] | None:
    """Fraction of the straight plate path p0 -> p1 (world xyz) at which the plate first comes
    down onto a brick's top face, and that brick; None if it never does. Sampled along the
    path (1 cm), so a plate that moves sideways into a taller brick also counts."""
    n = max(2, int(np.linalg.norm(p1 - p0) / 0.01) + 1)
    prev = p0
    for f in np.linspace(0.0, 1.0, n)[1:]:
        p = p0 + f * (p1 - p0)
        b = top_under(bricks, p[:2])
        if b is not None and p[2] < b.top - 1e-6:
            # Starting level with (or below) the top face and moving sideways: it is already
            # touching; otherwise find where the line crosses the top face.
            dz = prev[2] - p[2]
            f0 = f - 1.0 / (n - 1)
            if prev[2] > b.top and dz > 1e-12:
                f0 += (prev[2] - b.top) / dz / (n - 1)
            return max(0.0, min(1.0, f0)), b.id
        prev = p
    return None
