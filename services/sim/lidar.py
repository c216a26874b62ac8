"""A simulated Velodyne VLP-16: open3d ray casting over the scene, out as the sensor's packets.

One revolution at 10 Hz is 1800 firing sequences 0.2 deg apart (75 packets); each laser fires
2.304 us after the previous one, so its azimuth is a little later too, exactly as a decoder
reconstructs it. Ranges get Gaussian noise, returns beyond max range or at grazing incidence
drop out, and the reflectivity follows the material and the incidence angle.

Sensor frame (REP 103, as velodyne_decoder and the ROS driver output it): x forward (azimuth 0),
y left, z up along the spin axis; azimuth grows clockwise seen from above.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from services.sim.meshes import SceneMesh, hit_reflectivity, scene_mesh
from services.sim.vlp16_packets import (
    ELEVATION_DEG,
    FIRING_US,
    LASERS,
    SEQUENCE_US,
    VERTICAL_OFFSET_M,
    encode,
    ring_of_laser,
)
from services.sim.world import Scene

RPM = 600.0
SEQUENCES_PER_REV = 1800  # 0.2 deg azimuth steps at 600 rpm
STEP_DEG = 360.0 / SEQUENCES_PER_REV
MIN_RANGE = 0.4  # m; the VLP-16's blind zone
GRAZING_COS = (0.06, 0.2)  # |cos incidence| below the first never returns, above the second always


class Vlp16Sim:
    def __init__(
        self, scene: Scene, noise_sigma: float = 0.03, max_range: float = 100.0, seed: int = 0
    ) -> None:
        if noise_sigma < 0 or max_range <= MIN_RANGE:
            raise ValueError(
                f"vlp16: need noise_sigma >= 0 and max_range > {MIN_RANGE} m, "
                f"got {noise_sigma}, {max_range}"
            )
        self.noise_sigma = float(noise_sigma)
        self.max_range = float(max_range)
        self._rng = np.random.default_rng(seed)
        # Unit ray directions in the sensor frame, (1800, 16, 3), built once.
        az = np.deg2rad(
            np.arange(SEQUENCES_PER_REV)[:, None] * STEP_DEG
            + STEP_DEG * (np.arange(LASERS)[None, :] * FIRING_US / SEQUENCE_US)
        )
        om = np.deg2rad(ELEVATION_DEG)[None, :]
        self._dirs = np.stack(
            [np.cos(om) * np.cos(az), -np.cos(om) * np.sin(az), np.sin(om) * np.ones_like(az)],
            axis=-1,
        ).reshape(-1, 3)
        self._azimuth_cdeg = np.arange(SEQUENCES_PER_REV) * STEP_DEG * 100.0
        self._ring = np.tile(ring_of_laser(), SEQUENCES_PER_REV)
        self._origin = np.zeros((SEQUENCES_PER_REV * LASERS, 3))
        self._origin[:, 2] = np.tile(VERTICAL_OFFSET_M, SEQUENCES_PER_REV)
        self.set_scene(scene)

    def set_scene(self, scene: Scene) -> None:
        """Rebuild the ray-casting structure (after the world moved bricks)."""
        self._mesh: SceneMesh = scene_mesh(scene)
        self._rc = o3d.t.geometry.RaycastingScene()
        self._rc.add_triangles(
            o3d.core.Tensor(self._mesh.vertices), o3d.core.Tensor(self._mesh.triangles)
        )

    def scan(self, T_world_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One revolution: ranges (1800, 16) in metres (0 = no return) and reflectivity (1800, 16)."""
        R = T_world_sensor[:3, :3]
        d_world = (self._dirs @ R.T).astype(np.float32)
        origin = (self._origin @ R.T + T_world_sensor[:3, 3]).astype(np.float32)
        rays = o3d.core.Tensor(np.ascontiguousarray(np.hstack([origin, d_world])))
        hit = self._rc.cast_rays(rays)
        t = hit["t_hit"].numpy().astype(np.float64)
        prim = hit["primitive_ids"].numpy()
        normal = hit["primitive_normals"].numpy()
        ok = np.isfinite(t)
        obj = np.zeros(t.shape, np.int64)
        obj[ok] = self._mesh.tri_object[prim[ok]]
        cos_inc = np.abs(np.einsum("ij,ij->i", normal, d_world))
        p = np.clip((cos_inc - GRAZING_COS[0]) / (GRAZING_COS[1] - GRAZING_COS[0]), 0.0, 1.0)
        keep = ok & (self._rng.uniform(size=t.shape) < p)
        r = np.where(keep, t, 0.0)
        if self.noise_sigma > 0:
            r[keep] += self._rng.normal(0.0, self.noise_sigma, int(keep.sum()))
        keep &= (r >= MIN_RANGE) & (r <= self.max_range)
        r[~keep] = 0.0
        refl = np.zeros(t.shape, np.float32)
        pts = origin[keep] + d_world[keep] * t[keep, None]
        base = hit_reflectivity(self._mesh, obj[keep], pts)
        refl[keep] = base * (0.4 + 0.6 * cos_inc[keep]) + self._rng.normal(0, 2.0, int(keep.sum()))
        return r.reshape(SEQUENCES_PER_REV, LASERS), np.clip(refl, 0, 255).reshape(-1, LASERS)

    def _to_points(self, r: np.ndarray, refl: np.ndarray) -> np.ndarray:
        r = r.reshape(-1)
        ok = r > 0
        xyz = self._origin[ok] + self._dirs[ok] * r[ok, None]
        return np.column_stack([xyz, np.rint(refl.reshape(-1)[ok]), self._ring[ok]]).astype(
            np.float32
        )

    def points(self, T_world_sensor: np.ndarray) -> np.ndarray:
        """(N, 5) float32 x y z intensity ring in the SENSOR frame, one revolution.

        Ranges are quantised to the packets' 2 mm, so these are the points a driver decodes.
        """
        r, refl = self.scan(T_world_sensor)
        return self._to_points(np.rint(r / 0.002) * 0.002, refl)

    def packets(self, T_world_sensor: np.ndarray, t0_us: int = 0) -> list[bytes]:
        """One revolution as 75 VLP-16 data packets of 1206 bytes."""
        r, refl = self.scan(T_world_sensor)
        return encode(self._azimuth_cdeg, r, refl, t0_us)

    def revolution(
        self, T_world_sensor: np.ndarray, t0_us: int = 0
    ) -> tuple[np.ndarray, list[bytes]]:
        """Points and packets of the same revolution (the same noise in both)."""
        r, refl = self.scan(T_world_sensor)
        return self._to_points(np.rint(r / 0.002) * 0.002, refl), encode(
            self._azimuth_cdeg, r, refl, t0_us
        )
