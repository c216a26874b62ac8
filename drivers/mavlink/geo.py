"""Local north/east/down metres <-> WGS84 around a home point (flat earth: fine over an arena)."""

from __future__ import annotations

import math

EARTH_RADIUS = 6_378_137.0  # m, WGS84 equatorial


def to_geodetic(
    home: tuple[float, float, float], north: float, east: float, down: float
) -> tuple[float, float, float]:
    """(lat deg, lon deg, amsl m) of a local NED point."""
    lat0, lon0, alt0 = home
    lat = lat0 + math.degrees(north / EARTH_RADIUS)
    lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon, alt0 - down


def to_local(
    home: tuple[float, float, float], lat: float, lon: float, alt: float = math.nan
) -> tuple[float, float, float]:
    """(north, east, down) metres of a geodetic point relative to home."""
    lat0, lon0, alt0 = home
    north = math.radians(lat - lat0) * EARTH_RADIUS
    east = math.radians(lon - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
    return north, east, alt0 - alt


def inside_polygon(north: float, east: float, polygon: list[tuple[float, float]]) -> bool:
    """Even-odd ray casting over (north, east) vertices; points on an edge may go either way."""
    inside = False
    n = len(polygon)
    for i in range(n):
        (n1, e1), (n2, e2) = polygon[i], polygon[(i + 1) % n]
        if (e1 > east) != (e2 > east):
            cross = n1 + (east - e1) * (n2 - n1) / (e2 - e1)
            if north < cross:
                inside = not inside
    return inside
