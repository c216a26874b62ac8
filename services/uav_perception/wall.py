"""UAV wall localisation: side-face line segments matched to the W model, pose, geofence.

The W's four 4 m segments alternate at +-45 degrees about its axis, so segments 0 and 2
(and 1 and 3) are parallel and 4 m apart. The paper updates the wall pose whenever two
parallel segments of valid length 4 m apart are seen; the prior (the last or the
user-given wall pose, assumed never rotated by 180 degrees) tells which is which.
Here every matched segment adds constraints to one small least-squares problem:
a seen face is a line (its centreline is half the wall's depth further from the
camera), and a face of valid length also fixes its midpoint. Two parallel segments
4 m apart, two crossing segments, or one full segment all pin the pose down; a single
partial segment only corrects the target segment's line, onto which a goal can be
projected. A candidate wall reaching outside the geofence is never accepted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np

from services.uav_perception.wall_lines import (
    DepthView,
    LineParams,
    Segment,
    fit_segments,
    ground_z,
    view_points,
)
from services.vocab import UAV_WALL_DEPTH, UAV_WALL_SEGMENT_LENGTH


def w_model(length: float = UAV_WALL_SEGMENT_LENGTH) -> np.ndarray:
    """(4, 2, 2) segment end points of the W in its own frame (x along its axis, centred)."""
    pts = [np.zeros(2)]
    for k in range(4):
        a = -np.pi / 4 if k % 2 == 0 else np.pi / 4
        pts.append(pts[-1] + length * np.array([np.cos(a), np.sin(a)]))
    p = np.array(pts)
    p -= p.mean(axis=0)
    return np.stack([p[:-1], p[1:]], axis=1)


@dataclass(frozen=True)
class WallParams:
    lines: LineParams = LineParams()
    depth: float = UAV_WALL_DEPTH
    valid_length: tuple[float, float] = (3.4, 4.6)  # a face seen whole
    match_angle_deg: float = 15.0
    match_dist: float = 1.5  # m from the prior's segment line
    max_residual: float = 0.2  # m, a matched line's distance after the fit
    min_sv: float = 0.5  # conditioning of the translation: below, the pose is not pinned
    max_shift: float = 2.0  # m from the prior; beyond, a different structure
    max_rot_deg: float = 20.0


@dataclass
class WallEstimate:
    pose: tuple[float, float, float] | None  # (x, y, yaw) of the W in the world, None = no update
    segments: list[Segment] = field(default_factory=list)  # all segments found (faces)
    centrelines: list[tuple[np.ndarray, np.ndarray, int]] = field(default_factory=list)
    reasons: Counter[str] = field(default_factory=Counter)
    ground_z: float | None = None
    band_points: np.ndarray | None = None  # (N, 2) xy used, for pictures


def transform_model(pose: tuple[float, float, float], model: np.ndarray) -> np.ndarray:
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return model @ np.array([[c, s], [-s, c]]) + (x, y)


def inside_polygon(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    contour = np.asarray(poly, np.float32).reshape(-1, 1, 2)
    return np.array(
        [cv2.pointPolygonTest(contour, (float(x), float(y)), False) >= 0 for x, y in pts]
    )


def _centreline(seg: Segment, cam_xy: np.ndarray, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """The seen face moved half the wall's depth away from the camera that saw it."""
    u = seg.direction
    n = np.array([-u[1], u[0]])
    if n @ (0.5 * (seg.a + seg.b) - cam_xy) < 0:
        n = -n
    return seg.a + 0.5 * depth * n, seg.b + 0.5 * depth * n


def localise_wall(
    views: list[DepthView],
    prior: tuple[float, float, float],
    geofence: np.ndarray | None,
    params: WallParams = WallParams(),
    down: DepthView | None = None,
    seed: int = 0,
) -> WallEstimate:
    """Estimate the W's pose from depth views; `down` (if given) fixes the ground height."""
    est = WallEstimate(pose=None)
    lp = params.lines
    clouds = []
    for v in views:
        if v.depth is None or v.depth.ndim != 2 or v.depth.size == 0:
            est.reasons["depth_missing"] += 1
            continue
        clouds.append(view_points(v, lp.stride, lp.max_range, lp.min_range))
    if not clouds:
        est.reasons["no_depth"] += 1
        return est
    gz = None
    if down is not None and down.depth is not None and down.depth.ndim == 2:
        pts = view_points(down, 2 * lp.stride, lp.max_range, lp.min_range)
        gz = ground_z(pts, lp.ground_bin)
    if gz is None:  # no down view, or a carried brick fills it: the ground every view sees
        gz = ground_z(np.concatenate(clouds), lp.ground_bin)
    est.ground_z = gz
    if gz is None:
        est.reasons["no_ground"] += 1
        return est
    xy, owner = [], []
    for i, p in enumerate(clouds):
        h = p[:, 2] - gz
        keep = (h >= lp.band[0]) & (h <= lp.band[1])
        xy.append(p[keep, :2])
        owner.append(np.full(int(keep.sum()), i))
    pts, own = np.concatenate(xy), np.concatenate(owner)
    est.band_points = pts
    if len(pts) < lp.min_points:
        est.reasons["no_wall_points"] += 1
        return est
    segs = fit_segments(pts, own, lp, np.random.default_rng(seed))
    est.segments = segs
    if not segs:
        est.reasons["no_segments"] += 1
        return est
    if geofence is not None:
        inside = [bool(inside_polygon(geofence, np.stack([s.a, s.b])).all()) for s in segs]
        est.reasons["segment_outside_geofence"] += inside.count(False)
        segs = [s for s, ok in zip(segs, inside, strict=True) if ok]
    model = w_model()
    prior_w = transform_model(prior, model)
    cam_xy = [v.T_world_cam[:2, 3] for v in views]
    # Per model segment, the best-supported face wins: the top face's far edge (the top
    # sits at the band's upper limit) and depth noise can add weaker parallel lines.
    best: dict[int, tuple[np.ndarray, np.ndarray, Segment]] = {}
    for s in sorted(segs, key=lambda s: -s.n_points):
        c0, c1 = _centreline(s, cam_xy[min(s.view, len(cam_xy) - 1)], params.depth)
        k = _match(c0, c1, prior_w, params)
        if k is None:
            est.reasons["segment_unmatched"] += 1
        elif k in best:
            est.reasons["segment_duplicate"] += 1
        else:
            best[k] = (c0, c1, s)
    matches = []
    for k, (c0, c1, s) in sorted(best.items()):
        est.centrelines.append((c0, c1, k))
        matches.append((c0, c1, k, s.length))
    if not matches:
        est.reasons["no_match"] += 1
        return est
    pose = _solve(matches, model, prior, params, est.reasons)
    if pose is None:
        return est
    if geofence is not None:
        corners = transform_model(pose, model).reshape(-1, 2)
        if not inside_polygon(geofence, corners).all():
            est.reasons["wall_outside_geofence"] += 1
            return est
    est.pose = pose
    return est


def _match(c0: np.ndarray, c1: np.ndarray, prior_w: np.ndarray, params: WallParams) -> int | None:
    u = (c1 - c0) / max(float(np.linalg.norm(c1 - c0)), 1e-9)
    mid = 0.5 * (c0 + c1)
    best, best_d = None, params.match_dist
    for k, (a, b) in enumerate(prior_w):
        v = (b - a) / np.linalg.norm(b - a)
        if abs(float(u @ v)) < np.cos(np.deg2rad(params.match_angle_deg)):
            continue
        n = np.array([-v[1], v[0]])
        d = abs(float(n @ (mid - a)))
        t = float(v @ (mid - a))
        if -1.0 < t < np.linalg.norm(b - a) + 1.0 and d < best_d:
            best, best_d = k, d
    return best


def _solve(
    matches: list,
    model: np.ndarray,
    prior: tuple[float, float, float],
    params: WallParams,
    reasons: Counter[str],
) -> tuple[float, float, float] | None:
    # Yaw: length-weighted mean of each match's direction offset, folded near the prior
    # (a line has no direction; the prior's yaw says which way round the wall stands).
    offs, wts = [], []
    for c0, c1, k, length in matches:
        d = c1 - c0
        m = model[k, 1] - model[k, 0]
        off = np.arctan2(d[1], d[0]) - np.arctan2(m[1], m[0]) - prior[2]
        off = (off + np.pi / 2) % np.pi - np.pi / 2
        offs.append(off)
        wts.append(length)
    yaw = prior[2] + float(np.average(offs, weights=wts))
    if abs(yaw - prior[2]) > np.deg2rad(params.max_rot_deg):
        reasons["rotation_too_large"] += 1
        return None
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    # Lines first: two crossing centrelines fix the position (their meeting point is a
    # vertex of the W). Only when all seen lines are parallel does a face of valid length
    # add its midpoint, since face ends are the least reliable part (joints, noise).
    rows, rhs, along, along_rhs = [], [], [], []
    for c0, c1, k, length in matches:
        a, b = R @ model[k, 0], R @ model[k, 1]
        v = (b - a) / np.linalg.norm(b - a)
        n = np.array([-v[1], v[0]])
        mid = 0.5 * (c0 + c1)
        rows.append(n)
        rhs.append(n @ mid - n @ a)  # n . (t + a) = n . mid: the centreline lies on the model line
        if params.valid_length[0] <= length <= params.valid_length[1]:
            along.append(v)
            along_rhs.append(v @ mid - v @ (0.5 * (a + b)))
    A, y = np.array(rows), np.array(rhs)
    if np.linalg.svd(A, compute_uv=False)[-1] < params.min_sv and along:
        A, y = np.concatenate([A, along]), np.concatenate([y, along_rhs])
    if len(A) < 2 or np.linalg.svd(A, compute_uv=False)[-1] < params.min_sv:
        reasons["pose_not_constrained"] += 1
        return None
    t = np.linalg.lstsq(A, y, rcond=None)[0]
    res = np.abs(A @ t - y)
    if res.max() > params.max_residual:
        reasons["inconsistent_segments"] += 1
        return None
    if np.hypot(t[0] - prior[0], t[1] - prior[1]) > params.max_shift:
        reasons["shift_too_large"] += 1
        return None
    return float(t[0]), float(t[1]), yaw


def project_goal(goal_xy: np.ndarray, centreline: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The goal moved onto a detected segment's centreline (clamped to its ends)."""
    a, b = centreline
    d = b - a
    t = float(np.clip((goal_xy - a) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
    return a + t * d
