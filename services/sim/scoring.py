"""Scoring placed bricks against the blueprint's slots, with tolerances from config."""

from __future__ import annotations

from dataclasses import dataclass, field

import msgspec
import numpy as np

from services.sim.geometry import wrap_angle, yaw_of
from services.sim.world import SimBrick
from services.vocab import BrickType


class ScoringConfig(msgspec.Struct, frozen=True):
    position_tolerance: float = 0.1  # m, brick centre to slot centre
    yaw_tolerance_deg: float = 10.0  # a brick is symmetric, so yaw counts modulo 180 deg
    # Points per brick type; the paper gives 1-4 per UGV brick and 3-16 per UAV brick.
    ugv_points: dict[str, int] = msgspec.field(
        default_factory=lambda: {"R": 1, "G": 2, "B": 3, "O": 4}
    )
    uav_points: dict[str, int] = msgspec.field(
        default_factory=lambda: {"R": 3, "G": 6, "B": 9, "O": 16}
    )


@dataclass
class Score:
    points: int = 0
    matched: dict[str, str] = field(default_factory=dict)  # slot id -> brick id
    errors: dict[str, tuple[float, float]] = field(default_factory=dict)  # slot -> (m, deg)
    unmatched_bricks: list[str] = field(default_factory=list)  # placed, but in no slot


def score(
    bricks: list[SimBrick],
    slots: list[tuple[str, BrickType, np.ndarray]],
    config: ScoringConfig | None = None,
) -> Score:
    """Match every placed brick to the nearest free slot of its type within the tolerances."""
    c = config or ScoringConfig()
    out = Score()
    free = list(slots)
    for b in (b for b in bricks if b.status == "placed"):
        best, best_d = None, np.inf
        for slot in free:
            sid, t, T = slot
            if t != b.type:
                continue
            d = float(np.linalg.norm(b.pose[:3, 3] - T[:3, 3]))
            dyaw = abs(wrap_angle(2.0 * (yaw_of(b.pose) - yaw_of(T)))) / 2.0
            if d <= c.position_tolerance and np.rad2deg(dyaw) <= c.yaw_tolerance_deg and d < best_d:
                best, best_d = slot, d
                best_err = (d, float(np.rad2deg(dyaw)))
        if best is None:
            out.unmatched_bricks.append(b.id)
            continue
        free.remove(best)
        sid = best[0]
        out.matched[sid] = b.id
        out.errors[sid] = best_err
        table = c.uav_points if sid.startswith("uav") else c.ugv_points
        out.points += int(table.get(b.type.value, 0))
    return out
