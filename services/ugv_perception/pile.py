"""Rough pile detection from a LiDAR cloud (paper: "Rough Pile Detection").

Crop to the geofence, fit and remove the ground plane, cluster what stands on it, keep the
cluster whose extent fits the expected pile (which tells the UGV pile from the UAV pile and from
distractor crates), and put the pile frame on it: X along the 2D principal axis, Z up, the origin
at the middle of the cluster's extent on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.ugv_perception.model import finite_rows, points_in_polygon, pose_xyyaw, wrap
from services.ugv_perception.preprocess import fit_ground


@dataclass(frozen=True)
class PileParams:
    expected_size: tuple[float, float] = (5.8, 4.0)  # m, along / across the principal axis
    size_tol: float = 0.3  # relative size mismatch (a shortfall counts 0.65 of an excess)
    ground_dist: float = 0.08  # m above the plane; below is ground (VLP-16 noise is ~3 cm)
    max_height: float = 1.2  # m above the plane; taller things are walls and poles
    cell: float = 0.1  # m, clustering grid
    link: float = 1.0  # m; joins rows (0.4 m apart) and the far rings of a distant scan
    min_points: int = 30


@dataclass(frozen=True)
class Cluster:
    centre: np.ndarray  # (2,) middle of the extent, world xy
    yaw: float  # principal axis
    extent: np.ndarray  # (2,) along / across
    n_points: int
    score: float  # relative size mismatch, lower is better


@dataclass(frozen=True)
class PileDetection:
    found: bool
    reason: str
    pose: np.ndarray | None = None  # 4x4 T_base_pile
    points: np.ndarray | None = None  # (K,3) the kept cluster
    clusters: list[Cluster] = field(default_factory=list)
    above_ground: np.ndarray | None = None  # (L,3) all candidate points, for the picture
    ground_z: float | None = None


def principal_frame(xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(centre, yaw, extent) of a 2D point set: PCA axis, robust (1-99 %) extents."""
    mu = xy.mean(0)
    w, v = np.linalg.eigh(np.cov((xy - mu).T))
    ax = v[:, int(np.argmax(w))]
    yaw = float(np.arctan2(ax[1], ax[0]))
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    loc = (xy - mu) @ R
    lo, hi = np.percentile(loc, 1, axis=0), np.percentile(loc, 99, axis=0)
    centre = mu + R @ (0.5 * (lo + hi))
    return centre, yaw, hi - lo


def grid_clusters(xy: np.ndarray, cell: float, link: float) -> np.ndarray:
    """Label per point; points joined through occupied cells closer than `link`."""
    from scipy import ndimage

    ij = np.floor((xy - xy.min(0)) / cell).astype(np.int64)
    shape = tuple(ij.max(0) + 1)
    occ = np.zeros(shape, bool)
    occ[ij[:, 0], ij[:, 1]] = True
    r = max(1, int(np.ceil(0.5 * link / cell)))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    grown = ndimage.binary_dilation(occ, structure=(xx**2 + yy**2) <= r * r)
    lab, _ = ndimage.label(grown)
    return lab[ij[:, 0], ij[:, 1]]


def detect_pile(
    points: np.ndarray,
    geofence: np.ndarray | None = None,
    params: PileParams | None = None,
    yaw_hint: float | None = None,
    sensor_xy: np.ndarray | None = None,
    near_xy: np.ndarray | None = None,
) -> PileDetection:
    """Find the pile in a cloud given in a z-up frame; `yaw_hint` picks the sign of X.

    From afar only the near part of a flat pile is in view; with `sensor_xy` the centre is
    moved away from the sensor by half of what is missing of the expected extent. With
    `near_xy` (the world model's guess) the fitting cluster nearest to it wins; otherwise the
    best-fitting one (a partly seen UAV pile can fit about as well as the UGV pile)."""
    P = params or PileParams()
    if points.ndim != 2 or points.shape[1] < 3:
        return PileDetection(False, f"cloud must be (N,>=3), got shape {points.shape}")
    pts = points[:, :3].astype(np.float64)
    pts = pts[finite_rows(pts)]
    if geofence is not None and len(pts):
        pts = pts[points_in_polygon(pts[:, :2], np.asarray(geofence, float))]
    if len(pts) < P.min_points:
        return PileDetection(False, f"only {len(pts)} finite points inside the search area")
    sub = pts[:: max(1, len(pts) // 60_000)]
    g = fit_ground(sub, dist=0.05)
    if g is None:
        return PileDetection(False, "no ground plane found in the search area")
    h = g.height(pts)
    cand = pts[(h > P.ground_dist) & (h < P.max_height)]
    if len(cand) < P.min_points:
        return PileDetection(
            False, f"only {len(cand)} points stand on the ground", above_ground=cand, ground_z=g.z
        )
    labels = grid_clusters(cand[:, :2], P.cell, P.link)
    exp = np.array(P.expected_size)
    clusters: list[tuple[Cluster, np.ndarray]] = []
    for lab in np.unique(labels):
        m = labels == lab
        if m.sum() < P.min_points:
            continue
        centre, yaw, ext = principal_frame(cand[m, :2])
        rel = (ext - exp) / exp
        # seen from afar, part of a flat pile hides behind its near rows: smaller is likelier
        score = float(np.max(np.maximum(rel, -0.65 * rel)))
        clusters.append((Cluster(centre, yaw, ext, int(m.sum()), score), m))
    if not clusters:
        return PileDetection(False, "no cluster big enough", above_ground=cand, ground_z=g.z)
    fitting = [c for c in clusters if c[0].score <= P.size_tol]
    if near_xy is not None and fitting:
        best, m = min(fitting, key=lambda c: float(np.linalg.norm(c[0].centre - near_xy[:2])))
    else:
        best, m = min(clusters, key=lambda c: c[0].score)
    info = [c for c, _ in clusters]
    if best.score > P.size_tol:
        return PileDetection(
            False,
            f"no cluster of the expected pile size {exp[0]:.1f} x {exp[1]:.1f} m; closest is "
            f"{best.extent[0]:.1f} x {best.extent[1]:.1f} m",
            clusters=info,
            above_ground=cand,
            ground_z=g.z,
        )
    yaw = best.yaw
    centre = best.centre.copy()
    if sensor_xy is not None:
        axes = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
        away = centre - np.asarray(sensor_xy, float)[:2]
        for k in range(2):
            missing = max(0.0, exp[k] - best.extent[k])
            centre += np.sign(away @ axes[k]) * 0.5 * missing * axes[k]
    if yaw_hint is not None and abs(float(wrap(yaw - yaw_hint))) > np.pi / 2:
        yaw = float(wrap(yaw + np.pi))
    z = float(-(g.normal[:2] @ centre + g.d) / g.normal[2])
    T = pose_xyyaw(centre[0], centre[1], z, yaw)
    return PileDetection(True, "ok", T, cand[m], info, cand, g.z)
