"""The planner's settings: every field has a default taken from the paper or the issue."""

from __future__ import annotations

from typing import Any

import msgspec
import numpy as np

ArrayOrFloat = float | np.ndarray


class PlannerConfig(msgspec.Struct, kw_only=True, frozen=True):
    """Wall geometry and the UGV's reach model."""

    gap: float = 0.0
    """Gap between neighbouring bricks of a layer, metres."""
    stand_offset: float = 0.675
    """t_x: candidate stands are brick centres shifted right by this much (Lenz et al. 2020)."""
    reach: float = 0.675
    """Half-width of the arm's reach along the wall: a brick whose centre is within this
    distance of the stand is in reach."""
    orange_gap: float = 0.0
    """Gap between the two orange stacks, metres."""


def in_reach(stand_x: ArrayOrFloat, brick_centre: ArrayOrFloat, config: PlannerConfig) -> Any:
    """The one reach model: a brick is in reach when its centre is in [p - t, p + t].

    The search assumes that, for one stand, the bricks in reach of a layer are contiguous
    (true for any interval model); `wall.py` checks that and refuses otherwise. Works on
    floats and, element-wise, on numpy arrays.
    """
    return np.abs(brick_centre - stand_x) <= config.reach + 1e-9
