"""Render and sample: the parametrised world model as the scanner would see it.

Bricks are boxes in an open3d RaycastingScene (plus, optionally, the ground plane). Rays come
either from a dense spherical grid around the sensor (the model cloud used for alignment, voxel
filtered to uniform density) or from the scan's own rays (what each measured ray should have hit,
which the confidence stage compares against the measurement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUND = -1  # label of ground hits
VOXEL = 0.02  # m, the paper's d


@dataclass(frozen=True)
class ModelCloud:
    points: np.ndarray  # (M,3)
    normals: np.ndarray  # (M,3), pointing towards the sensor
    labels: np.ndarray  # (M,) brick index, or GROUND

    def of(self, j: int) -> np.ndarray:
        return self.points[self.labels == j]


_UNIT_BOX = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float64
)
# Triangles of the 8-corner box above, outward winding.
_BOX_TRIS = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # -x, +x
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # -y, +y
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # -z, +z
    ],
    dtype=np.uint32,
)  # fmt: skip


def box_corners(poses: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(N,8,3) corners of boxes with (N,4,4) centre poses and (N,3) sizes."""
    local = _UNIT_BOX[None] * sizes[:, None, :]
    return np.einsum("nij,nkj->nki", poses[:, :3, :3], local) + poses[:, None, :3, 3]


class Renderer:
    """A ray-casting scene of boxes; build once per model pose, cast many rays."""

    def __init__(self, poses: np.ndarray, sizes: np.ndarray, ground_z: float | None = None) -> None:
        import open3d as o3d  # slow import; only where used

        self._scene = o3d.t.geometry.RaycastingScene()
        self._label_of_geom: dict[int, int] = {}
        corners = box_corners(poses, sizes)
        for j in range(len(poses)):
            gid = self._scene.add_triangles(
                o3d.core.Tensor(corners[j].astype(np.float32)), o3d.core.Tensor(_BOX_TRIS)
            )
            self._label_of_geom[int(gid)] = j
        if ground_z is not None:
            c = corners.reshape(-1, 3)[:, :2].mean(0) if len(poses) else np.zeros(2)
            r = 50.0
            v = np.array(
                [[c[0] - r, c[1] - r, ground_z], [c[0] + r, c[1] - r, ground_z],
                 [c[0] + r, c[1] + r, ground_z], [c[0] - r, c[1] + r, ground_z]],
                dtype=np.float32,
            )  # fmt: skip
            gid = self._scene.add_triangles(
                o3d.core.Tensor(v), o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
            )
            self._label_of_geom[int(gid)] = GROUND
        self._lut_keys = np.array(list(self._label_of_geom), dtype=np.int64)
        self._lut_vals = np.array(list(self._label_of_geom.values()), dtype=np.int64)

    def cast(
        self, origins: np.ndarray, dirs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Hit points, normals (towards the ray origin), labels (-2 = miss) and ranges."""
        import open3d as o3d

        rays = np.concatenate([origins, dirs], axis=1).astype(np.float32)
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        n = ans["primitive_normals"].numpy().astype(np.float64)
        hit = np.isfinite(t)
        labels = np.full(len(t), -2, dtype=np.int64)
        if hit.any():
            idx = np.searchsorted(self._lut_keys, gid[hit], sorter=np.argsort(self._lut_keys))
            labels[hit] = self._lut_vals[np.argsort(self._lut_keys)][idx]
        flip = np.einsum("ij,ij->i", n, dirs) > 0
        n[flip] *= -1
        pts = origins + dirs * np.where(hit, t, 0.0)[:, None]
        return pts, n, labels, t


def dense_rays(
    origin: np.ndarray, corners: np.ndarray, spacing: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """A spherical grid of rays from `origin` covering `corners` ((K,3) points), fine enough
    that neighbouring rays land about `spacing` apart on the nearest corner."""
    d = corners - origin
    rng = np.linalg.norm(d, axis=1)
    az = np.arctan2(d[:, 1], d[:, 0])
    az0 = np.angle(np.mean(np.exp(1j * az)))
    daz = (az - az0 + np.pi) % (2 * np.pi) - np.pi
    el = np.arcsin(np.clip(d[:, 2] / np.maximum(rng, 1e-9), -1, 1))
    step = spacing / max(float(rng.min()), 0.3)
    margin = 2 * step
    a = np.arange(daz.min() - margin, daz.max() + margin, step) + az0
    e = np.arange(el.min() - margin, el.max() + margin, step)
    if len(a) * len(e) > 2_000_000:  # keep the cost bounded for a very close sensor
        k = np.sqrt(len(a) * len(e) / 2_000_000)
        a, e = a[:: int(np.ceil(k))], e[:: int(np.ceil(k))]
    A, E = np.meshgrid(a, e, indexing="xy")
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    return np.broadcast_to(origin, dirs.shape).astype(np.float64), dirs


def voxel_pick(points: np.ndarray, voxel: float = VOXEL) -> np.ndarray:
    """Indices of one point per occupied voxel (uniform density, labels and normals kept)."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    _, idx = np.unique(voxel_keys(points, voxel), return_index=True)
    return np.sort(idx)


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 per voxel (a 1-D unique is much faster than np.unique(axis=0))."""
    k = np.floor(points / voxel).astype(np.int64)
    k -= k.min(0)
    span = k.max(0) + 1
    return (k[:, 0] * span[1] + k[:, 1]) * span[2] + k[:, 2]


def render_model(
    poses: np.ndarray,
    sizes: np.ndarray,
    sensor_origins: np.ndarray | None = None,
    ground_z: float | None = None,
    ground_margin: float = 0.3,
    voxel: float = VOXEL,
    rays: tuple[np.ndarray, np.ndarray] | None = None,
) -> ModelCloud:
    """The model cloud as the scanner would see it, voxel filtered.

    With `rays` (origins, unit directions) the model is sampled exactly where the scanner's
    rays fall, so its density matches the measurement; otherwise a dense spherical grid is cast
    from each of `sensor_origins`. With `ground_z` the ground is rendered too, but only within
    `ground_margin` of the bricks' footprint (the part that constrains the lowest layer)."""
    r = Renderer(poses, sizes, ground_z)
    corners = box_corners(poses, sizes).reshape(-1, 3)
    lo, hi = corners.min(0) - ground_margin, corners.max(0) + ground_margin
    if ground_z is not None:
        box = np.array([[x, y, ground_z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
        corners = np.concatenate([corners, box])
    if rays is not None:
        batches = [rays]
    else:
        assert sensor_origins is not None, "render_model needs rays or sensor origins"
        batches = [dense_rays(o, corners) for o in np.atleast_2d(sensor_origins)]
    P, N, L = [], [], []
    for orig, dirs in batches:
        p, n, lab, _ = r.cast(orig, dirs)
        keep = lab >= -1
        if ground_z is not None:
            near = np.all((p[:, :2] >= lo[:2]) & (p[:, :2] <= hi[:2]), axis=1)
            keep &= (lab >= 0) | near
        P.append(p[keep])
        N.append(n[keep])
        L.append(lab[keep])
    p, n, lab = np.concatenate(P), np.concatenate(N), np.concatenate(L)
    idx = voxel_pick(p, voxel)
    return ModelCloud(p[idx], n[idx], lab[idx])


def scan_rays(points: np.ndarray, origins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rays (origins, unit directions) along which a scan's points were measured."""
    v = points - origins
    rng = np.linalg.norm(v, axis=1)
    ok = rng > 1e-6
    return origins[ok], v[ok] / rng[ok, None]


def representative_origins(origins: np.ndarray, k: int = 4) -> np.ndarray:
    """Up to k well spread distinct sensor origins out of the per-point origins of a scan."""
    u = np.unique(np.round(origins, 2), axis=0)
    if len(u) <= k:
        return u
    pick = [0]
    d = np.linalg.norm(u - u[0], axis=1)
    for _ in range(k - 1):  # farthest-point sampling
        pick.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(u - u[pick[-1]], axis=1))
    return u[pick]
