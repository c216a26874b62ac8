"""Pictures a person can check, one per stage (OpenCV drawing; arrays in, BGR images out)."""

from __future__ import annotations

import cv2
import numpy as np

from services.ugv_perception.render import box_corners


class TopDown:
    """World xy -> pixels for a square view of `size` m around `centre`."""

    def __init__(self, centre: np.ndarray, size: float, px: int = 900) -> None:
        self.c, self.s, self.px = np.asarray(centre, float)[:2], size / px, px
        self.img = np.full((px, px, 3), 255, np.uint8)

    def uv(self, xy: np.ndarray) -> np.ndarray:
        d = (np.atleast_2d(xy)[:, :2] - self.c) / self.s
        return np.stack([self.px / 2 + d[:, 0], self.px / 2 - d[:, 1]], 1).astype(np.int32)

    def points(self, xy: np.ndarray, bgr: tuple[int, int, int], r: int = 1) -> None:
        for u, v in self.uv(xy)[:: max(1, len(xy) // 60000)]:
            cv2.circle(self.img, (int(u), int(v)), r, bgr, -1)

    def poly(self, xy: np.ndarray, bgr: tuple[int, int, int], t: int = 2) -> None:
        cv2.polylines(self.img, [self.uv(xy).reshape(-1, 1, 2)], True, bgr, t, cv2.LINE_AA)

    def frame(self, T: np.ndarray, length: float = 1.0, label: str = "") -> None:
        o = self.uv(T[:2, 3])[0]
        for k, col in ((0, (0, 0, 230)), (1, (0, 170, 0))):
            e = self.uv(T[:2, 3] + length * T[:2, k])[0]
            cv2.arrowedLine(
                self.img, tuple(map(int, o)), tuple(map(int, e)), col, 2, tipLength=0.15
            )
        if label:
            self.text(label, o + (8, -8))

    def text(self, s: str, at: tuple[int, int] | np.ndarray = (10, 25), bgr=(20, 20, 20)) -> None:
        cv2.putText(self.img, s, tuple(map(int, at)), cv2.FONT_HERSHEY_SIMPLEX, 0.55, bgr, 1,
                    cv2.LINE_AA)  # fmt: skip

    def boxes(self, poses: np.ndarray, sizes: np.ndarray, bgr, t: int = 1) -> None:
        for c in box_corners(poses, sizes):
            self.poly(c[[0, 2, 6, 4], :2], bgr, t)


def pile_picture(det, sensor_xy: np.ndarray, geofence: np.ndarray | None, truth=None) -> np.ndarray:
    centre = det.pose[:2, 3] if det.found else np.asarray(sensor_xy)[:2]
    v = TopDown(centre, 16.0)
    if det.above_ground is not None:
        v.points(det.above_ground, (200, 140, 60))  # candidates above the ground: blue
    if det.points is not None:
        v.points(det.points, (40, 40, 220), 2)  # the kept cluster: red
    if geofence is not None:
        v.poly(np.asarray(geofence), (0, 200, 230), 3)
    cv2.circle(v.img, tuple(map(int, v.uv(sensor_xy)[0])), 6, (0, 0, 0), -1)
    v.text("robot", v.uv(sensor_xy)[0] + (8, 4))
    if truth is not None:
        v.frame(truth, 1.0, "truth")
    if det.found:
        v.frame(det.pose, 1.5, "detected pile")
    v.text(f"pile detection: {det.reason}  (candidates blue, kept cluster red, geofence yellow)")
    return v.img


def marker_picture(rgb: np.ndarray, det) -> np.ndarray:
    """Input | yellow-near-magenta | magenta-near-yellow | fused clusters with the winner."""
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    y = cv2.cvtColor(det.yellow, cv2.COLOR_GRAY2BGR)
    m = cv2.cvtColor(det.magenta, cv2.COLOR_GRAY2BGR)
    lab = det.fused_labels
    fused = np.zeros_like(bgr)
    rng = np.random.default_rng(0)
    cols = rng.integers(60, 200, (int(lab.max()) + 1, 3)).astype(np.uint8)
    cols[0] = 0
    fused[:] = cols[lab]
    if det.winner > 0:
        fused[lab == det.winner] = (0, 220, 255)
    for u, v in det.corners.astype(int):
        cv2.circle(fused, (int(u), int(v)), 3, (0, 0, 255), -1)
    tiles = [bgr, y, m, fused]
    names = ["input", "yellow near magenta", "magenta near yellow", "clusters, corners, winner"]
    for t, n in zip(tiles, names, strict=True):
        cv2.putText(t, n, (15, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (0, 255, 0), 2, cv2.LINE_AA)
    top, bot = np.hstack(tiles[:2]), np.hstack(tiles[2:])
    return cv2.resize(np.vstack([top, bot]), None, fx=0.5, fy=0.5)


def marker_result_picture(res, points: np.ndarray, truth=None) -> np.ndarray:
    centre = res.pose[:2, 3] + 1.6 if res.found else points.mean(0)
    v = TopDown(centre, 6.0)
    v.points(points, (180, 60, 200))
    if res.rect is not None:
        v.poly(res.rect, (0, 140, 255), 2)
    if truth is not None:
        v.frame(truth, 0.8, "truth")
    if res.found:
        v.frame(res.pose, 1.2, "marker (inner corner)")
    v.text(f"marker: {res.reason}, sides {res.sides[0]:.2f} x {res.sides[1]:.2f} m")
    return v.img


def alignment_picture(scan_pts, sizes, before, after, conf=None, title="") -> np.ndarray:
    """Top-down: scan (orange), model before (purple) and after (green; grey = confidence < 0.5)."""
    c = box_corners(after, sizes).reshape(-1, 3)
    mid = 0.5 * (c.min(0) + c.max(0))
    v = TopDown(mid, float(np.max(c.max(0) - c.min(0))) + 1.0, 1100)
    near = np.all(np.abs(scan_pts[:, :2] - mid[:2]) < 0.5 * v.s * v.px, axis=1)
    v.points(scan_pts[near], (60, 160, 255))
    v.boxes(before, sizes, (200, 60, 160), 1)
    for j in range(len(after)):
        col = (0, 160, 0) if conf is None or conf[j] >= 0.5 else (140, 140, 140)
        v.boxes(after[j : j + 1], sizes[j : j + 1], col, 2)
    v.text(title + "  scan orange, before purple, after green (grey: confidence < 0.5)")
    return v.img
