"""The geofence: a polygon (north, east metres around home) and an altitude floor/ceiling.

Pure. The paper's UAV flew into the arena net because a rushed set-up left the geofence
wrong; here every setpoint is checked against it before it leaves, and refused ones are
counted by reason so a wrong fence shows up in numbers, not in the net.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np


class FenceError(ValueError):
    """The fence itself is unusable (too few vertices, self-intersecting, floor >= ceiling)."""


def _segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Proper crossing of two segments in 2-D (touching at an end point does not count)."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


class Geofence:
    def __init__(self, polygon: Sequence[Sequence[float]], floor: float, ceiling: float) -> None:
        pts = np.asarray(polygon, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise FenceError("geofence polygon needs at least 3 [north, east] vertices")
        if not np.all(np.isfinite(pts)):
            raise FenceError("geofence polygon has a non-finite vertex")
        if not (math.isfinite(floor) and math.isfinite(ceiling)) or floor >= ceiling:
            raise FenceError(f"altitude floor {floor} must be below the ceiling {ceiling}")
        n = len(pts)
        for i in range(n):
            for j in range(i + 2, n):
                if i == 0 and j == n - 1:
                    continue  # neighbours through the closing edge
                if _segments_cross(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                    raise FenceError(f"geofence polygon crosses itself (edges {i} and {j})")
        x, y = pts[:, 0], pts[:, 1]
        if abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) < 1e-6:
            raise FenceError("geofence polygon has no area")
        self.polygon = pts
        self.floor = float(floor)
        self.ceiling = float(ceiling)

    def inside_polygon(self, north: float, east: float) -> bool:
        inside = False
        pts = self.polygon
        for i in range(len(pts)):
            (n1, e1), (n2, e2) = pts[i - 1], pts[i]
            if (e1 > east) != (e2 > east) and north < n1 + (east - e1) * (n2 - n1) / (e2 - e1):
                inside = not inside
        return inside

    def violation(self, north: float, east: float, altitude: float) -> str | None:
        """Why this point is not allowed, or None when it is."""
        if not all(math.isfinite(v) for v in (north, east, altitude)):
            return "not finite"
        if altitude > self.ceiling:
            return "above ceiling"
        if altitude < self.floor:
            return "below floor"
        if not self.inside_polygon(north, east):
            return "outside polygon"
        return None

    def path_leaves(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """True if the straight line a->b crosses the fence (matters for concave fences)."""
        p, q = np.asarray(a, float), np.asarray(b, float)
        pts = self.polygon
        return any(_segments_cross(p, q, pts[i - 1], pts[i]) for i in range(len(pts)))


class SetpointGuard:
    """Checks every setpoint; counts accepted and refused (by reason)."""

    def __init__(self, fence: Geofence, check_path: bool = True) -> None:
        self.fence = fence
        self.check_path = check_path
        self.accepted = 0
        self.refused: Counter[str] = Counter()

    def check(
        self,
        setpoint: tuple[float, float, float],
        current: tuple[float, float, float] | None = None,
    ) -> str | None:
        """None if the setpoint (north, east, altitude) may go out; else the reason it may not."""
        reason = self.fence.violation(*setpoint)
        if (
            reason is None
            and self.check_path
            and current is not None
            and all(math.isfinite(v) for v in current[:2])
            and self.fence.inside_polygon(*current[:2])
        ):
            if self.fence.path_leaves(current[:2], setpoint[:2]):
                reason = "path leaves polygon"
        if reason is None:
            self.accepted += 1
        else:
            self.refused[reason] += 1
        return reason

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())
