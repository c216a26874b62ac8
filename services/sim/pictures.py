"""PNGs a person can check: a top-down arena map, a LiDAR scan seen from above, depth in colour.

All images are RGB uint8 (convert to BGR for cv2.imwrite, which `write_png` does).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from services.sim.geometry import box_corners
from services.sim.ground import MARKER_RGB, marker_polygons
from services.sim.world import Scene


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write {path}")


def depth_colour(depth: np.ndarray, max_m: float = 10.0) -> np.ndarray:
    """Depth in metres as a colour image; holes (0) black."""
    d8 = np.clip(depth / max_m * 255.0, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(d8, cv2.COLORMAP_TURBO)[..., ::-1].copy()
    out[depth <= 0] = 0
    return out


class _Canvas:
    def __init__(self, centre: np.ndarray, half: float, px: int) -> None:
        self.c, self.s, self.px = np.asarray(centre, float), px / (2 * half), px
        self.img = np.full((px, px, 3), 40, np.uint8)

    def uv(self, xy: np.ndarray) -> np.ndarray:
        d = (np.asarray(xy)[..., :2] - self.c) * self.s
        return np.stack([self.px / 2 + d[..., 0], self.px / 2 - d[..., 1]], -1)

    def poly(self, xy: np.ndarray, rgb, filled: bool = True, thickness: int = 1) -> None:
        pts = np.round(self.uv(xy) * 4).astype(np.int32)
        if filled:
            cv2.fillPoly(self.img, [pts], tuple(int(c) for c in rgb), cv2.LINE_AA, shift=2)
        else:
            cv2.polylines(
                self.img, [pts], True, tuple(int(c) for c in rgb), thickness, cv2.LINE_AA, shift=2
            )


def arena_map(scene: Scene, px: int = 1000, centre=None, half: float | None = None) -> np.ndarray:
    """Top-down map: ground, geofence (yellow), marker, W wall, poles, distractors, bricks."""
    if centre is None:
        centre = np.zeros(2)
    half = half or 0.5 * max(scene.arena_size) + 1.0
    cv = _Canvas(centre, half, px)
    hx, hy = 0.5 * scene.arena_size[0], 0.5 * scene.arena_size[1]
    cv.poly(np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]), scene.ground_rgb)
    if len(scene.geofence):
        cv.poly(scene.geofence, (240, 220, 30), filled=False, thickness=2)
    if scene.ugv_marker_pose is not None:
        strips, _ = marker_polygons(scene.ugv_marker_pose)
        for s in strips:
            cv.poly(s, MARKER_RGB)
    for o in scene.boxes:
        cv.poly(box_corners(o.pose, o.size)[[0, 2, 6, 4]], o.rgb)
    for b in scene.bricks:
        cv.poly(box_corners(b.pose, b.size)[[0, 2, 6, 4]], b.rgb)
        if b.status in ("placed", "dropped"):
            cv.poly(box_corners(b.pose, b.size)[[0, 2, 6, 4]], (255, 255, 255), filled=False)
    for _, _, T in scene.slots:
        p = cv.uv(T[:2, 3])
        cv2.circle(cv.img, (int(p[0]), int(p[1])), 1, (255, 255, 255), -1)
    return cv.img


def scan_map(
    scene: Scene,
    points_world: np.ndarray,
    T_world_sensor: np.ndarray,
    half: float = 6.0,
    px: int = 900,
) -> np.ndarray:
    """LiDAR returns from above around the sensor, coloured by height, over the arena map."""
    c = T_world_sensor[:2, 3]
    img = arena_map(scene, px, centre=c, half=half)
    img = (0.5 * img).astype(np.uint8)
    cv = _Canvas(c, half, px)
    uv = np.round(cv.uv(points_world[:, :2])).astype(int)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < px) & (uv[:, 1] >= 0) & (uv[:, 1] < px)
    z8 = np.clip(points_world[ok, 2] / 1.0 * 255, 0, 255).astype(np.uint8)
    colours = cv2.applyColorMap(z8.reshape(-1, 1), cv2.COLORMAP_TURBO).reshape(-1, 3)[:, ::-1]
    img[uv[ok, 1], uv[ok, 0]] = colours
    s = np.round(cv.uv(c)).astype(int)
    cv2.circle(img, (int(s[0]), int(s[1])), 6, (255, 255, 255), 2)
    return img
