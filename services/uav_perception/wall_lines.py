"""Wall points from depth, and the line segments RANSAC finds in them (top-down, 2D).

The top of the UAV wall was unknown before the competition, so the side walls are
used: the ground height comes from depth (the down camera's, or each camera's own
ground), only points 1.0-1.7 m above the ground are kept, and they are projected to
the ground plane where each wall segment's side face is a line (Lenz et al. 2020).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.uav_perception.camera import CameraModel


@dataclass
class DepthView:
    depth: np.ndarray  # (H, W) float32 metres along the optical axis, 0 = hole
    cam: CameraModel
    T_world_cam: np.ndarray  # attitude and xy from the autopilot; z may be off, see ground


@dataclass(frozen=True)
class LineParams:
    band: tuple[float, float] = (1.0, 1.7)  # m above ground
    stride: int = 4  # use every stride-th depth pixel in each direction
    max_range: float = 15.0
    # m: nearer returns are the UAV's own gripper and the brick hanging from it, not the scene
    min_range: float = 1.0
    ground_bin: float = 0.05
    iterations: int = 150
    inlier_dist: float = 0.15  # D435 depth noise is ~6 cm (1 sigma) at 5 m
    max_lines: int = 6
    min_points: int = 40
    gap: float = 0.5  # m along a line that splits it into segments
    min_length: float = 0.8


@dataclass
class Segment:
    a: np.ndarray  # (2,) world xy, end points of the seen face
    b: np.ndarray
    n_points: int
    rms: float  # m, inlier distance to the line
    view: int  # the view that contributed most points

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.b - self.a))

    @property
    def direction(self) -> np.ndarray:
        return (self.b - self.a) / max(self.length, 1e-9)


def view_points(
    view: DepthView, stride: int, max_range: float, min_range: float = 0.1
) -> np.ndarray:
    """(N, 3) world points of a depth image, every `stride`-th pixel, holes and returns
    nearer than `min_range` dropped."""
    d = view.depth[::stride, ::stride].astype(np.float64)
    cam = view.cam
    v, u = np.mgrid[0 : view.depth.shape[0] : stride, 0 : view.depth.shape[1] : stride]
    ok = np.isfinite(d) & (d > min_range) & (d < max_range)
    z = d[ok]
    x = (u[ok] - cam.cx) / cam.fx * z
    y = (v[ok] - cam.cy) / cam.fy * z
    p = np.stack([x, y, z], axis=1)
    T = view.T_world_cam
    return p @ T[:3, :3].T + T[:3, 3]


def ground_z(points: np.ndarray, bin_size: float = 0.05) -> float | None:
    """World z of the ground: the lowest strongly populated height, refined by a median."""
    if len(points) < 50:
        return None
    z = points[:, 2]
    lo, hi = np.percentile(z, [0.5, 99.5])
    if hi - lo < bin_size:
        return float(np.median(z))
    counts, edges = np.histogram(z, bins=max(1, int(np.ceil((hi - lo) / bin_size))), range=(lo, hi))
    strong = np.flatnonzero(counts >= max(0.3 * counts.max(), 20))
    if len(strong) == 0:
        return None
    c = 0.5 * (edges[strong[0]] + edges[strong[0] + 1])
    near = z[np.abs(z - c) < 1.5 * bin_size]
    return float(np.median(near))


def fit_segments(
    xy: np.ndarray, owner: np.ndarray, params: LineParams, rng: np.random.Generator
) -> list[Segment]:
    """Greedy RANSAC lines in 2D, each split at gaps into segments of at least min_length."""
    segments: list[Segment] = []
    pool = np.arange(len(xy))
    for _ in range(params.max_lines):
        if len(pool) < params.min_points:
            break
        p = xy[pool]
        i, j = rng.integers(0, len(p), (2, params.iterations))
        d = p[j] - p[i]
        norm = np.linalg.norm(d, axis=1)
        good = norm > 0.3
        if not good.any():
            break
        i, d, norm = i[good], d[good], norm[good]
        n = np.stack([-d[:, 1], d[:, 0]], axis=1) / norm[:, None]
        c = np.sum(n * p[i], axis=1)
        score = np.zeros(len(i), np.int64)
        for k0 in range(0, len(i), 32):  # chunks keep the distance matrix small
            dist = np.abs(p @ n[k0 : k0 + 32].T - c[k0 : k0 + 32])
            score[k0 : k0 + 32] = (dist < params.inlier_dist).sum(axis=0)
        best = int(score.argmax())
        if score[best] < params.min_points:
            break
        inl = np.abs(p @ n[best] - c[best]) < params.inlier_dist
        segments += _split(p[inl], owner[pool[inl]], params)
        pool = pool[~inl]
    return segments


def _split(pts: np.ndarray, owner: np.ndarray, params: LineParams) -> list[Segment]:
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    u = vt[0]
    t = (pts - centre) @ u
    order = np.argsort(t)
    t, pts, owner = t[order], pts[order], owner[order]
    cuts = np.flatnonzero(np.diff(t) > params.gap) + 1
    out = []
    for run in np.split(np.arange(len(t)), cuts):
        if len(run) < params.min_points or t[run[-1]] - t[run[0]] < params.min_length:
            continue
        q = pts[run]
        c = q.mean(axis=0)
        _, _, vt = np.linalg.svd(q - c, full_matrices=False)
        du = vt[0]
        s = (q - c) @ du
        # Robust extent: the outermost 1 % are depth speckle at the face's edges.
        s0, s1 = np.percentile(s, [0.5, 99.5])
        rms = float(np.sqrt(np.mean(((q - c) @ vt[1]) ** 2)))
        view = int(np.bincount(owner[run]).argmax())
        out.append(Segment(c + s0 * du, c + s1 * du, len(run), rms, view))
    return out
