"""What the mission store knows about one brick, and the statuses a brick can be in."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Status(enum.StrEnum):
    IN_PILE = "in_pile"
    IN_STORAGE = "in_storage"  # bin k, level n (UGV only)
    HELD = "held"
    PLACED = "placed"  # at wall slot
    DROPPED = "dropped"
    UNUSABLE = "unusable"


@dataclass(frozen=True)
class Brick:
    id: int
    key: str  # identity from where it was first seen (its pile position), stable across resets
    type: str  # blueprint token R/G/B/O
    status: str
    pose: tuple[float, ...] | None = None  # x, y, z, yaw in the arena frame
    pose_source: str = ""  # what the pose came from: detection, storage plan, wall plan
    bin: int | None = None
    level: int | None = None
    slot: str | None = None
    attempts: int = 0
    confidence: float = 0.0
    colour: str = ""


COLOUR = {"R": "red", "G": "green", "B": "blue", "O": "orange"}


def pile_key(pose: tuple[float, ...] | list[float], grid: float = 0.1) -> str:
    """A brick's identity: its pile position on a 10 cm grid (piles are not moved by resets)."""
    return "p" + ":".join(str(round(c / grid)) for c in pose[:3])
