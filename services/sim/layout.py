"""Where things stand in the arena, and the brick layouts of the two piles and the walls.

`ArenaLayout` is the nominal plan (config can change it, see `services.sim.config`); the scene
generators perturb it from a seed. Pile layouts are in the pile frame (X along the long axis).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.sim.geometry import pose
from services.vocab import (
    BRICK_HEIGHT,
    UAV_WALL_SEGMENT_LENGTH,
    UGV_WALL_CENTRE_OFFSET,
    BrickType,
)

O, B, G, R = BrickType.ORANGE, BrickType.BLUE, BrickType.GREEN, BrickType.RED  # noqa: E741


@dataclass
class PileRow:
    type: BrickType
    count: int
    pitch: float  # m between neighbouring brick centres across the row


@dataclass
class ArenaLayout:
    """Nominal positions (x, y, yaw in world, arena centred at the origin)."""

    ugv_pile: tuple[float, float, float] = (-10.0, -14.0, 0.3)
    uav_pile: tuple[float, float, float] = (10.0, -14.0, -0.2)
    ugv_marker: tuple[float, float, float] = (-9.0, 9.0, 0.15)
    uav_wall: tuple[float, float, float] = (8.0, 12.0, 0.0)  # centre of the W, yaw of its axis
    distractor_pile: tuple[float, float, float] = (0.0, -20.0, 0.5)
    geofence_margin: float = 1.0  # m inside the arena border
    pole_spacing: float = 10.0  # netting poles along the border
    pile_jitter_xy: float = 0.5  # seeded perturbation of the piles, marker and wall
    pile_jitter_yaw_deg: float = 8.0
    # Rows of the piles, stacked along the pile's X; bricks lie with their long axis along X.
    ugv_rows: list[PileRow] = field(
        default_factory=lambda: [
            PileRow(O, 10, 0.40),
            PileRow(B, 5, 0.40),
            PileRow(G, 10, 0.40),
            PileRow(R, 10, 0.40),
            PileRow(R, 10, 0.40),
        ]
    )
    uav_rows: list[PileRow] = field(
        default_factory=lambda: [
            PileRow(O, 4, 0.6),
            PileRow(B, 6, 0.6),
            PileRow(G, 12, 0.5),
            PileRow(R, 12, 0.5),
            PileRow(R, 12, 0.5),
        ]
    )
    row_gap: float = 0.4  # m between rows along the pile's X


def pile_slots(rows: list[PileRow], row_gap: float) -> list[tuple[BrickType, np.ndarray]]:
    """Nominal brick poses in the pile frame, centred on the pile's origin, lying on the ground."""
    total_x = sum(r.type.length for r in rows) + row_gap * (len(rows) - 1)
    x = -0.5 * total_x
    out: list[tuple[BrickType, np.ndarray]] = []
    for row in rows:
        cx = x + 0.5 * row.type.length
        for k in range(row.count):
            cy = (k - 0.5 * (row.count - 1)) * row.pitch
            out.append((row.type, pose(cx, cy, 0.5 * BRICK_HEIGHT)))
        x += row.type.length + row_gap
    return out


# --- the UGV wall at the L marker ------------------------------------------------------------
# Marker frame: origin at the L's inner corner, x along the RGB arm, y along the orange arm,
# both strips 0.4 m wide lying at negative y (RGB arm) and negative x (orange arm). The wall
# stands centred on the strips.


def ugv_wall_slots(
    marker_pose: np.ndarray, layers: list[list[BrickType]]
) -> list[tuple[str, BrickType, np.ndarray]]:
    """(slot id, type, T_world_brick) of the UGV wall; layers bottom first, R/G/B tokens.

    Every layer also holds two orange bricks end to end on the orange arm (two stacks of 5).
    """
    slots: list[tuple[str, BrickType, np.ndarray]] = []
    for li, layer in enumerate(layers):
        z = (li + 0.5) * BRICK_HEIGHT
        for k in range(2):
            y = (k + 0.5) * O.length
            T = pose(UGV_WALL_CENTRE_OFFSET, y, z, np.pi / 2)
            slots.append((f"ugv-L{li}-O{k}", O, marker_pose @ T))
        x = 0.0
        for k, t in enumerate(layer):
            T = pose(x + 0.5 * t.length, UGV_WALL_CENTRE_OFFSET, z)
            slots.append((f"ugv-L{li}-{k}", t, marker_pose @ T))
            x += t.length
    return slots


# --- the UAV W wall --------------------------------------------------------------------------
def uav_wall_polyline(centre: tuple[float, float, float]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Four 4 m segments at alternating +-45 degrees about the wall's axis: a W."""
    cx, cy, yaw = centre
    d = UAV_WALL_SEGMENT_LENGTH
    pts = [np.zeros(2)]
    for k in range(4):
        a = -np.pi / 4 if k % 2 == 0 else np.pi / 4
        pts.append(pts[-1] + d * np.array([np.cos(a), np.sin(a)]))
    pts = np.array(pts)
    pts -= pts.mean(axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    pts = pts @ np.array([[c, s], [-s, c]]) + (cx, cy)
    return [(pts[k].copy(), pts[k + 1].copy()) for k in range(4)]


def uav_wall_slots(
    segments: list[tuple[np.ndarray, np.ndarray]],
    layers: list[list[BrickType]],
    wall_height: float,
) -> list[tuple[str, BrickType, np.ndarray]]:
    """Slots on top of the W wall; each layer lists 21 R/G/B tokens (segments 1-3), bottom first.

    Segment 4 holds two orange bricks per layer. Bricks are spaced evenly with equal gaps.
    """
    slots: list[tuple[str, BrickType, np.ndarray]] = []
    for li, layer in enumerate(layers):
        z = wall_height + (li + 0.5) * BRICK_HEIGHT
        groups = [layer[0:7], layer[7:14], layer[14:21], [O, O]]
        for si, types in enumerate(groups):
            a, b = segments[si]
            u = (b - a) / np.linalg.norm(b - a)
            yaw = float(np.arctan2(u[1], u[0]))
            seg_len = float(np.linalg.norm(b - a))
            gap = (seg_len - sum(t.length for t in types)) / len(types)
            s = 0.5 * gap
            for k, t in enumerate(types):
                c = a + u * (s + 0.5 * t.length)
                slots.append((f"uav-L{li}-S{si}-{k}", t, pose(c[0], c[1], z, yaw)))
                s += t.length + gap
    return slots


def random_layer(rng: np.random.Generator) -> list[BrickType]:
    """One segment-layer: a uniform permutation of R R R R G G B (the organisers' rule)."""
    layer = [R, R, R, R, G, G, B]
    rng.shuffle(layer)
    return layer
