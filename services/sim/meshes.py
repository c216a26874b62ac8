"""The scene as one triangle soup with a triangle -> object table, for ray casting.

Object 0 is the ground (a square far larger than the arena); then every brick, then every
static box. Held bricks are included (a gripper's brick shadows the sensor like any other).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.sim.geometry import BOX_FACES, box_corners, inv
from services.sim.world import REFLECTIVITY, Scene
from services.vocab import PATCH_SIZE

GROUND_HALF = 500.0  # m; beyond the VLP-16's 100 m range in every direction
# Two triangles per face, kept counter-clockwise from outside.
_TRI = np.concatenate([BOX_FACES[:, [0, 1, 2]], BOX_FACES[:, [0, 2, 3]]])


@dataclass
class SceneMesh:
    vertices: np.ndarray  # (V, 3) float32 world
    triangles: np.ndarray  # (T, 3) uint32
    tri_object: np.ndarray  # (T,) int32 index into `kinds`
    kinds: list[str]  # per object: "ground", "brick", or a Box kind
    reflectivity: np.ndarray  # (O,) float32 per object
    T_brick_world: np.ndarray  # (O, 4, 4) inverse poses (identity for non-bricks), for patch tests
    brick_half: np.ndarray  # (O, 3) half extents of bricks (0 for other objects)


def scene_mesh(scene: Scene) -> SceneMesh:
    g = GROUND_HALF
    verts = [np.array([[-g, -g, 0.0], [g, -g, 0.0], [g, g, 0.0], [-g, g, 0.0]])]
    tris = [np.array([[0, 1, 2], [0, 2, 3]])]
    tri_obj = [np.zeros(2, np.int32)]
    kinds = ["ground"]
    T_inv = [np.eye(4)]
    half = [np.zeros(3)]
    n = 4
    solids = [("brick", b.pose, b.size) for b in scene.bricks]
    solids += [(o.kind, o.pose, o.size) for o in scene.boxes]
    for k, (kind, T, size) in enumerate(solids, start=1):
        verts.append(box_corners(T, size))
        tris.append(_TRI + n)
        tri_obj.append(np.full(12, k, np.int32))
        kinds.append(kind)
        T_inv.append(inv(T) if kind == "brick" else np.eye(4))
        half.append(0.5 * np.asarray(size) if kind == "brick" else np.zeros(3))
        n += 8
    return SceneMesh(
        vertices=np.concatenate(verts).astype(np.float32),
        triangles=np.concatenate(tris).astype(np.uint32),
        tri_object=np.concatenate(tri_obj),
        kinds=kinds,
        reflectivity=np.array([REFLECTIVITY[k] for k in kinds], np.float32),
        T_brick_world=np.array(T_inv),
        brick_half=np.array(half),
    )


def hit_reflectivity(mesh: SceneMesh, obj: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Reflectivity of each hit: the object's, or the patch's where a brick's top patch was hit."""
    refl = mesh.reflectivity[obj].copy()
    is_brick = mesh.brick_half[obj, 2] > 0
    if np.any(is_brick):
        idx = np.nonzero(is_brick)[0]
        Ti = mesh.T_brick_world[obj[idx]]
        local = np.einsum("nij,nj->ni", Ti[:, :3, :3], points[idx]) + Ti[:, :3, 3]
        top = local[:, 2] > mesh.brick_half[obj[idx], 2] - 1e-3
        on_patch = (np.abs(local[:, 0]) <= 0.5 * PATCH_SIZE[0]) & (
            np.abs(local[:, 1]) <= 0.5 * PATCH_SIZE[1]
        )
        refl[idx[top & on_patch]] = REFLECTIVITY["patch"]
    return refl
