"""Scan preprocessing shared by the alignment stages: crop, voxel filter, ground removal,
normals towards the scanner, and a nearest-neighbour index over the result."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.ugv_perception.model import Scan
from services.ugv_perception.render import VOXEL, voxel_keys


@dataclass(frozen=True)
class Ground:
    normal: np.ndarray  # (3,), pointing up
    d: float  # plane: normal . p + d = 0

    @property
    def z(self) -> float:
        """Height of the plane under the origin (the ground is near-horizontal)."""
        return float(-self.d / self.normal[2])

    def height(self, p: np.ndarray) -> np.ndarray:
        return p @ self.normal + self.d


def fit_ground(
    points: np.ndarray, dist: float = 0.05, max_tilt_deg: float = 10.0, seed: int = 0
) -> Ground | None:
    """The dominant near-horizontal plane (open3d RANSAC), refined by least squares on the
    inliers; None when there is no such plane. The lowest candidate wins over brick tops."""
    import open3d as o3d

    if len(points) < 50:
        return None
    o3d.utility.random.seed(seed)
    rest = points
    found: list[tuple[Ground, int]] = []
    for _ in range(3):  # the biggest plane may be the top of a brick layer; look at a few
        if len(rest) < 50:
            break
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rest))
        (a, b, c, d), inl = pc.segment_plane(dist, 3, 1000)
        inl = np.asarray(inl)
        if len(inl) < 50:
            break
        n = np.array([a, b, c]) * (1 if c > 0 else -1)
        if np.degrees(np.arccos(min(1.0, n[2]))) <= max_tilt_deg:
            found.append((_refine(rest, n, float(d if c > 0 else -d), dist), len(inl)))
        mask = np.ones(len(rest), bool)
        mask[inl] = False
        rest = rest[mask]
    if not found:
        return None
    biggest = max(k for _, k in found)
    # of the planes with a fair share of support, the lowest is the ground
    return min((g for g, k in found if k >= 0.3 * biggest), key=lambda g: g.z)


def _refine(points: np.ndarray, n: np.ndarray, d: float, dist: float) -> Ground:
    """Least-squares plane on the RANSAC inliers, re-selected with a shrinking band: the band
    of a 3 cm-noise scan otherwise tilts the plane by the odd brick bottom it includes."""
    g = Ground(n, d)
    for band in (dist, 0.8 * dist, 0.6 * dist):
        q = points[np.abs(g.height(points)) < band]
        if len(q) < 10:
            break
        cen = q.mean(0)
        _, _, vt = np.linalg.svd(q - cen, full_matrices=False)
        n2 = vt[2] if vt[2][2] > 0 else -vt[2]
        g = Ground(n2, float(-n2 @ cen))
    return g


def crop_cube(scan: Scan, centre: np.ndarray, half: float) -> Scan:
    keep = np.all(np.abs(scan.points - centre) <= half, axis=1)
    return Scan(scan.points[keep], scan.origins[keep])


def voxel_scan(scan: Scan, voxel: float = VOXEL) -> Scan:
    """Voxel-grid filter keeping, per voxel, the centroid and one sensor origin."""
    return voxel_scan_inverse(scan, voxel)[0]


def voxel_scan_inverse(scan: Scan, voxel: float = VOXEL) -> tuple[Scan, np.ndarray]:
    """`voxel_scan` and, per input point, the index of the voxel it fell into."""
    if len(scan.points) == 0:
        return scan, np.zeros(0, np.int64)
    keys = voxel_keys(scan.points, voxel)
    _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    inv = inv.ravel()
    cnt = np.bincount(inv)
    cen = np.stack([np.bincount(inv, scan.points[:, k]) for k in range(3)], 1) / cnt[:, None]
    return Scan(cen, scan.origins[first]), inv


def scan_normals(scan: Scan, radius: float = 0.08, max_nn: int = 30) -> np.ndarray:
    """Normals from local neighbourhoods, flipped to point towards the sensor that saw them."""
    import open3d as o3d

    if len(scan.points) < 3:
        return np.zeros((len(scan.points), 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scan.points))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    n = np.asarray(pc.normals).copy()
    flip = np.einsum("ij,ij->i", n, scan.origins - scan.points) < 0
    n[flip] *= -1
    return n


class NearestIndex:
    """Vectorised 1-NN queries into a fixed cloud (open3d's nns over a tensor)."""

    def __init__(self, points: np.ndarray) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.points = points
        self._nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(points.astype(np.float64)))
        self._nns.knn_index()

    def query(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index of and distance to the nearest indexed point for every row of q."""
        if len(q) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        idx, d2 = self._nns.knn_search(self._o3d.core.Tensor(q.astype(np.float64)), 1)
        return idx.numpy()[:, 0].astype(np.int64), np.sqrt(d2.numpy()[:, 0])


@dataclass(frozen=True)
class Prepared:
    """The scan ready for registration: above-ground points, their normals, and an index."""

    scan: Scan
    normals: np.ndarray
    cropped: Scan  # voxel filtered, ground still in: its rays sample the model
    ground: Ground | None
    index: NearestIndex | None
    # per point of `scan`: how many measurements its voxel centroid averages (the per-brick
    # optimisation averages them further over brick faces, see correspond.face_cells)
    counts: np.ndarray | None = None


def prepare(scan: Scan, centre: np.ndarray, half: float, ground_dist: float = 0.08) -> Prepared:
    s, vox = voxel_scan_inverse(crop_cube(scan, centre, half))
    counts = np.bincount(vox, minlength=len(s.points)).astype(np.float64)
    cropped = s
    g = fit_ground(s.points)
    if g is not None:
        keep = g.height(s.points) > ground_dist
        s, counts = Scan(s.points[keep], s.origins[keep]), counts[keep]
    n = scan_normals(s)
    idx = NearestIndex(s.points) if len(s.points) else None
    return Prepared(s, n, cropped, g, idx, counts)
