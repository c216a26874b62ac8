"""The peer's copy of the geofence, rebuilt from uploaded fence items (mission_type 1).

MAVSDK's MissionRawServer hands fence uploads to the same callback as missions; routing on
mission_type keeps a fence upload from overwriting the mission and vice versa.
"""

from __future__ import annotations

import math
from typing import Any

from .geo import inside_polygon, to_local

MISSION_TYPE_MISSION, MISSION_TYPE_FENCE = 0, 1
POLY_INCLUSION, POLY_EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5001, 5002, 5003, 5004


class FenceStore:
    def __init__(self, home: tuple[float, float, float]) -> None:
        self.home = home
        self.inclusion: list[list[tuple[float, float]]] = []
        self.exclusion: list[list[tuple[float, float]]] = []
        self.circles: list[tuple[float, float, float, bool]] = []  # n, e, radius, inclusion
        self.mission: list[Any] = []

    def route(self, items: list[Any]) -> str:
        """Store a received plan where it belongs; return 'fence' or 'mission'."""
        if items and all(int(i.mission_type) == MISSION_TYPE_FENCE for i in items):
            self._load_fence(items)
            return "fence"
        self.mission = [i for i in items if int(i.mission_type) == MISSION_TYPE_MISSION]
        return "mission"

    def _load_fence(self, items: list[Any]) -> None:
        self.inclusion, self.exclusion, self.circles = [], [], []
        current: list[tuple[float, float]] = []
        for item in items:
            n, e, _ = to_local(self.home, item.x * 1e-7, item.y * 1e-7, self.home[2])
            if item.command in (POLY_INCLUSION, POLY_EXCLUSION):
                current.append((n, e))
                if len(current) >= int(item.param1):
                    (self.inclusion if item.command == POLY_INCLUSION else self.exclusion).append(
                        current
                    )
                    current = []
            elif item.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
                self.circles.append((n, e, float(item.param1), item.command == CIRCLE_INCLUSION))

    def allows(self, north: float, east: float, altitude: float, params: dict[str, float]) -> bool:
        if not params["BW_GF_MIN_ALT"] <= altitude <= params["GF_MAX_VER_DIST"]:
            return False
        if any(inside_polygon(north, east, p) for p in self.exclusion):
            return False
        for n, e, r, incl in self.circles:
            if (math.hypot(north - n, east - e) <= r) != incl:
                return False
        if self.inclusion:
            return any(inside_polygon(north, east, p) for p in self.inclusion)
        return True
