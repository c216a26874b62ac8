"""What the UAV machine knows of its wall before it looks (pure; plain lists, so they persist).

The W: four 4 m segments end to end, alternating at -45 and +45 degrees about the W's axis,
centred on the W's origin (the frame UAV perception reports the wall in: x, y of the centre,
yaw of the axis). The blueprint (one line per layer, top layer first, 21 R/G/B tokens) fills
segments 1-3, 7 bricks each, spaced with equal gaps and half a gap at either end (3.6 m of
brick on a 4 m segment, the organisers' rule); segment 4's two orange bricks per layer are
not the UAV's. Slot poses are brick centres in the W frame, [x, y, z above the wall top, yaw].
"""

from __future__ import annotations

import math
from typing import Any

from services.vocab import BRICK_HEIGHT, BRICK_LENGTH, UAV_WALL_SEGMENT_LENGTH, BrickType

SEGMENT_BRICKS = 7  # R/G/B bricks per segment and layer in the blueprint


def w_segments(length: float = UAV_WALL_SEGMENT_LENGTH) -> list[tuple[list[float], list[float]]]:
    """The W's four segments, (start, end) xy in its own frame."""
    pts = [(0.0, 0.0)]
    for k in range(4):
        a = -math.pi / 4 if k % 2 == 0 else math.pi / 4
        pts.append((pts[-1][0] + length * math.cos(a), pts[-1][1] + length * math.sin(a)))
    cx = sum(p[0] for p in pts) / len(pts)
    cy = sum(p[1] for p in pts) / len(pts)
    p = [[x - cx, y - cy] for x, y in pts]
    return [(p[k], p[k + 1]) for k in range(4)]


def blueprint_slots(blueprint: list[str]) -> list[dict[str, Any]]:
    """Blueprint -> wall slots in build order (bottom layer first, then along segments 1-3):
    `{"slot": "U:<segment>:<layer>:<k>", "type", "rel": [x, y, z, yaw] in the W frame}`."""
    segments = w_segments()
    out = []
    for layer, line in enumerate(reversed(blueprint)):
        tokens = line.split()
        for seg in range(len(tokens) // SEGMENT_BRICKS):
            types = tokens[SEGMENT_BRICKS * seg : SEGMENT_BRICKS * (seg + 1)]
            (ax, ay), (bx, by) = segments[seg]
            seg_len = math.hypot(bx - ax, by - ay)
            ux, uy = (bx - ax) / seg_len, (by - ay) / seg_len
            lengths = [BRICK_LENGTH[BrickType(t)] for t in types]
            gap = (seg_len - sum(lengths)) / len(types)
            s = 0.5 * gap
            for i, (tok, length) in enumerate(zip(types, lengths, strict=True)):
                c = s + 0.5 * length
                rel = [ax + ux * c, ay + uy * c, (layer + 0.5) * BRICK_HEIGHT, math.atan2(uy, ux)]
                out.append({"slot": f"U:{seg}:{layer}:{i}", "type": tok,
                            "rel": [round(v, 4) for v in rel]})  # fmt: skip
                s += length + gap
    return out
