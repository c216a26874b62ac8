"""Wall-marker detection in camera images (paper: "Marker Detection").

Per image: HSV masks of the marker's yellow and magenta, kept only where the other colour is
near (the marker's pattern); corners present in both masks vote for the connected clusters of
the fused mask; the winning cluster's pixels are projected onto the ground plane through the
camera pose. Over a window of frames (the arm moves, the camera's view is small): Euclidean
clustering of the projections, the minimum-area rectangle of the biggest cluster, the L's
outer corner opposite the rectangle corner farthest from all points, and a check of the sides.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from services.ugv_perception.pile import grid_clusters
from services.vocab import MARKER_ARM_LENGTH, MARKER_ARM_WIDTH

# OpenCV HSV (H in 0..179). Yellow squares and magenta strips of the L.
YELLOW_HSV = ((18, 110, 90), (38, 255, 255))
MAGENTA_HSV = ((138, 90, 60), (172, 255, 255))


@dataclass(frozen=True)
class MarkerParams:
    near_px: int = 9  # "close to the other colour"
    corner_match_px: float = 4.0
    max_corners: int = 400
    min_votes: int = 4
    min_pixels: int = 150
    ground_z: float = 0.0
    max_range: float = 12.0  # m along the ground; far projections are too coarse
    window: float = 10.0  # s of projections that are accumulated
    cell: float = 0.05
    link: float = 0.3
    side_tol: float = 0.6  # m below / above the 4 m arm length
    arm_width: float = MARKER_ARM_WIDTH


@dataclass(frozen=True)
class ImageDetection:
    found: bool
    reason: str
    yellow: np.ndarray  # masks, for the picture
    magenta: np.ndarray
    fused_labels: np.ndarray
    winner: int
    corners: np.ndarray  # (K,2) common corners (x, y pixels)
    ground_points: np.ndarray  # (M,2) world xy of the winning cluster


@dataclass(frozen=True)
class MarkerResult:
    found: bool
    reason: str
    pose: np.ndarray | None = None  # 4x4 T_world_marker, origin at the L's inner corner
    line_dir: np.ndarray | None = None  # (3,) the wall's front line direction (marker x)
    rect: np.ndarray | None = None  # (4,2) rectangle corners, for the picture
    cluster: np.ndarray | None = None  # (K,2)
    sides: tuple[float, float] = (0.0, 0.0)


def colour_masks(rgb: np.ndarray, p: MarkerParams) -> tuple[np.ndarray, np.ndarray]:
    """Yellow-near-magenta and magenta-near-yellow masks (uint8 0/255)."""
    import cv2

    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    y = cv2.inRange(hsv, np.array(YELLOW_HSV[0]), np.array(YELLOW_HSV[1]))
    m = cv2.inRange(hsv, np.array(MAGENTA_HSV[0]), np.array(MAGENTA_HSV[1]))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.near_px + 1, 2 * p.near_px + 1))
    return cv2.bitwise_and(y, cv2.dilate(m, k)), cv2.bitwise_and(m, cv2.dilate(y, k))


def _corners(mask: np.ndarray, p: MarkerParams) -> np.ndarray:
    import cv2

    c = cv2.goodFeaturesToTrack(mask, p.max_corners, 0.05, 3, blockSize=5)
    return np.zeros((0, 2)) if c is None else c.reshape(-1, 2)


def project_to_ground(
    uv: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, ground_z: float
) -> np.ndarray:
    """World xy where the pixels' rays meet the plane z = ground_z (rays that never do drop)."""
    rays = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(K).T
    d = rays @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ground_z - o[2]) / d[:, 2]
    ok = np.isfinite(t) & (t > 0)
    return (o[None] + d[ok] * t[ok, None])[:, :2]


def detect_in_image(
    rgb: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, params: MarkerParams | None = None
) -> ImageDetection:
    import cv2

    p = params or MarkerParams()
    empty = np.zeros((0, 2))
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        z = np.zeros((1, 1), np.uint8)
        return ImageDetection(False, f"image must be HxWx3 uint8, got {rgb.shape} {rgb.dtype}",
                              z, z, z.astype(np.int32), -1, empty, empty)  # fmt: skip
    ym, mm = colour_masks(rgb, p)
    fused = cv2.morphologyEx(cv2.bitwise_or(ym, mm), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, labels = cv2.connectedComponents(fused, connectivity=8)
    cy, cm = _corners(ym, p), _corners(mm, p)
    if len(cy) == 0 or len(cm) == 0 or n <= 1:
        return ImageDetection(False, "no yellow/magenta pattern in view", ym, mm, labels, -1,
                              empty, empty)  # fmt: skip
    d = np.linalg.norm(cy[:, None] - cm[None], axis=2)
    common = cy[d.min(1) <= p.corner_match_px]
    ij = np.clip(np.round(common).astype(int), 0, [rgb.shape[1] - 1, rgb.shape[0] - 1])
    votes = np.bincount(labels[ij[:, 1], ij[:, 0]], minlength=n)
    votes[0] = 0
    win = int(np.argmax(votes))
    if votes[win] < p.min_votes:
        return ImageDetection(False, f"best cluster has {votes[win]} corner votes", ym, mm,
                              labels, -1, common, empty)  # fmt: skip
    vs, us = np.nonzero(labels == win)
    if len(us) < p.min_pixels:
        return ImageDetection(False, "marker cluster too small", ym, mm, labels, win, common, empty)
    step = max(1, len(us) // 20000)  # the projection only needs the shape
    g = project_to_ground(np.column_stack([us[::step], vs[::step]]).astype(float), K,
                          T_world_cam, p.ground_z)  # fmt: skip
    g = g[np.linalg.norm(g - T_world_cam[:2, 3], axis=1) < p.max_range]
    return ImageDetection(True, "ok", ym, mm, labels, win, common, g)


class MarkerAccumulator:
    """Ground projections of the last `window` seconds; time is passed in (pure)."""

    def __init__(self, window: float = 10.0) -> None:
        self.window = window
        self._items: deque[tuple[float, np.ndarray]] = deque()

    def add(self, t: float, ground_xy: np.ndarray) -> None:
        self._items.append((t, ground_xy))
        while self._items and self._items[0][0] < t - self.window:
            self._items.popleft()

    def points(self) -> np.ndarray:
        if not self._items:
            return np.zeros((0, 2))
        return np.concatenate([g for _, g in self._items])


def _rectangle(pts: np.ndarray) -> np.ndarray:
    """(4,2) corners of the L's bounding rectangle, in order.

    A full L fits a 4 x 4 m square and a 5.66 x 2.83 m rectangle along its diagonal with the
    same area, so the minimum-area rectangle may come out diagonal; then the one at 45 deg to
    it, which has the arms as sides, is the L's."""
    import cv2

    (cx, cy), (w, h), ang = cv2.minAreaRect(pts.astype(np.float32))
    best = None
    for a in (np.deg2rad(ang), np.deg2rad(ang + 45.0)):
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        loc = pts @ R
        lo, hi = loc.min(0), loc.max(0)
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]) @ R.T
        squareness = abs((hi - lo)[0] - (hi - lo)[1]) / max((hi - lo).max(), 1e-9)
        if best is None or squareness < best[0] - 0.05:
            best = (squareness, corners)
    return best[1]


def estimate_marker(ground_xy: np.ndarray, params: MarkerParams | None = None) -> MarkerResult:
    """The L's pose from accumulated ground points (world xy)."""

    p = params or MarkerParams()
    pts = ground_xy[np.all(np.isfinite(ground_xy), axis=1)] if len(ground_xy) else ground_xy
    if len(pts) < 50:
        return MarkerResult(False, f"only {len(pts)} marker points on the ground")
    pts = np.unique(np.round(pts / (0.5 * p.cell)), axis=0) * (0.5 * p.cell)  # even density
    lab = grid_clusters(pts, p.cell, p.link)
    big = np.bincount(lab).argmax()
    cl = pts[lab == big]
    rect = _rectangle(cl)
    sides = (float(np.linalg.norm(rect[1] - rect[0])), float(np.linalg.norm(rect[2] - rect[1])))
    arm = MARKER_ARM_LENGTH
    if not all(arm - p.side_tol <= s <= arm + p.side_tol for s in sides):
        return MarkerResult(False, f"marker sides {sides[0]:.2f} x {sides[1]:.2f} m, expected "
                            f"{arm:.1f} m", rect=rect, cluster=cl, sides=sides)  # fmt: skip
    from scipy.spatial import cKDTree

    empty = int(np.argmax(cKDTree(cl).query(rect)[0]))  # inside the L's bend, nothing lies
    o = rect[(empty + 2) % 4]  # the outer corner of the L
    a, b = rect[(empty + 1) % 4], rect[(empty + 3) % 4]
    u, v = (a - o) / np.linalg.norm(a - o), (b - o) / np.linalg.norm(b - o)
    if u[0] * v[1] - u[1] * v[0] < 0:  # x arm first: the y arm is 90 deg counter-clockwise
        u, v = v, u
    # The masks' closing and pixel footprint grow the L a little all round; take the growth
    # measured on the arms' length off the outer corner too.
    lu, lv = np.linalg.norm(a - o), np.linalg.norm(b - o)
    if (a - o) @ u < 0.5 * lu:  # u came from b after the swap above
        lu, lv = lv, lu
    grow_u, grow_v = np.clip(0.5 * (lu - arm), 0, 0.1), np.clip(0.5 * (lv - arm), 0, 0.1)
    inner = o + (p.arm_width + grow_u) * u + (p.arm_width + grow_v) * v
    T = np.eye(4)
    T[:3, 0] = (*u, 0.0)
    T[:3, 1] = (-u[1], u[0], 0.0)
    T[:3, 2] = (0.0, 0.0, 1.0)
    T[:3, 3] = (*inner, p.ground_z)
    return MarkerResult(True, "ok", T, T[:3, 0].copy(), rect, cl, sides)
