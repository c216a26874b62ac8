"""Simulated RGB-D camera: pinhole RGB with shading and noise, and D435-like depth.

Geometry comes from the z-buffer rasteriser (`services.sim.raster`), which gives what
casting a ray through every pixel centre gives. Colour: the hit face's colour with Lambert
shading from a fixed sun, the white patch on every brick's top, the L marker's magenta with
yellow squares and a sand texture on the ground, sensor noise and optional over-exposure.
Depth: z in metres (float32, 0 = hole) with noise growing with the square of range, holes at
depth edges, at grazing incidence, below 0.28 m and beyond 10 m, and a few random ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from services.sim.geometry import TOP_FACE, inv
from services.sim.ground import ground_layer
from services.sim.raster import ZBuffer, box_faces_cam, in_view
from services.sim.world import Scene
from services.vocab import PATCH_RGB, PATCH_SIZE

SUN = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
AMBIENT = 0.5
SKY_RGB = (170, 200, 235)
RGB_NOISE_SIGMA = 2.5
DEPTH_RANGE = (0.28, 10.0)  # m, D435-like


@dataclass
class Intrinsics:
    width: int = 1280
    height: int = 720
    fx: float = 910.0
    fy: float = 910.0
    cx: float = 640.0
    cy: float = 360.0

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 m, 0 = hole
    true_depth: np.ndarray  # (H, W) float32 m without noise or holes, 0 = sky
    brick_index: np.ndarray  # (H, W) int32 index into scene.bricks, -1 = not a brick
    patch: np.ndarray  # (H, W) bool: pixel shows a brick's white patch


@lru_cache(maxsize=8)
def _ray_norm(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    u = (np.arange(width, dtype=np.float32) - cx) / fx
    v = (np.arange(height, dtype=np.float32) - cy) / fy
    return np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2).astype(np.float32)


def _solids(scene: Scene):
    poses = [b.pose for b in scene.bricks] + [o.pose for o in scene.boxes]
    sizes = [b.size for b in scene.bricks] + [np.asarray(o.size, float) for o in scene.boxes]
    rgbs = [b.rgb for b in scene.bricks] + [o.rgb for o in scene.boxes]
    return np.array(poses).reshape(-1, 4, 4), np.array(sizes).reshape(-1, 3), rgbs


def render(
    scene: Scene,
    T_world_cam: np.ndarray,
    K: Intrinsics,
    seed: int = 0,
    overexposure: float = 0.0,
    exact: bool = True,
    labels: bool = True,
) -> Frame:
    """One RGB-D frame with per-pixel ground truth (which brick, which pixels are patch).

    exact: pixel-centre coverage at outlines (what ray casting gives); False lets outlines grow
    by up to half a pixel, for speed. labels=False skips the ground-truth maps.
    """
    W, H, Km = K.width, K.height, K.matrix()
    T_cw = inv(T_world_cam)
    zb = ZBuffer(Km, W, H, exact=exact)
    n_ground = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
    zb.ground(n_ground, T_cw[:3, 3])
    poses, sizes, rgbs = _solids(scene)
    n_bricks = len(scene.bricks)
    # Face table: row 0 the sky (face id -1), row 1 the ground (id 0), rows 2.. the visible
    # faces (ids 1..F), then the patches (ids F+1..), so per-pixel lookups are one np.take.
    if len(poses):
        faces, normals, corners = box_faces_cam(T_cw, poses, sizes)
        keep = in_view(faces.reshape(len(poses), 24, 3), Km, W, H)
        facing = (np.einsum("mfi,mfi->mf", normals, faces[:, :, 0, :]) < 0) & keep[:, None]
        ms, fs = np.nonzero(facing)
    else:
        ms = fs = np.zeros(0, np.int64)
    n_faces = len(ms)
    normals_world = np.einsum("fij,fj->fi", poses[ms, :3, :3], _FACE_NORMALS[fs])
    shade = AMBIENT + (1 - AMBIENT) * np.maximum(normals_world @ SUN, 0.0)
    rgb_arr = np.array(rgbs, float).reshape(-1, 3)
    tops = np.nonzero((fs == TOP_FACE) & (ms < n_bricks))[0]
    rgb_lut = np.concatenate(
        [
            np.array([SKY_RGB, (0, 0, 0)], float),
            shade[:, None] * rgb_arr[ms],
            shade[tops, None] * np.asarray(PATCH_RGB, float)[None, :],
        ]
    )
    if n_faces:
        polys, nrm = faces[ms, fs], normals[ms, fs]
        zb.faces(np.arange(1, n_faces + 1), polys, nrm, owner=ms, corners=corners)
        for j, k in enumerate(tops):
            m = ms[k]
            zb.decal(n_faces + 1 + j, k + 1, _patch_cam(T_cw, poses[m], sizes[m]))
        plane_c = np.abs(np.einsum("fi,fi->f", nrm, polys[:, 0]))
    else:
        plane_c = np.zeros(0)
    row = zb.face_id + 1
    w = zb.inv_depth
    # Colours packed as RGBA uint32, so composing is 2-D takes and wheres (3x faster than 3-D).
    lut = np.zeros((len(rgb_lut), 4), np.uint8)
    lut[:, :3] = np.clip(rgb_lut, 0, 255)
    lut32 = lut.view(np.uint32).ravel()

    ground_shade = AMBIENT + (1 - AMBIENT) * float(SUN[2])
    ground = cv2.cvtColor(
        ground_layer(scene, T_cw, Km, W, H, shade=ground_shade), cv2.COLOR_RGB2RGBA
    )
    small = len(lut) <= 256
    row8 = row.astype(np.uint8) if small else None
    if small:  # cv2.LUT is several times faster than np.take, for 8-bit indices
        lut256 = np.zeros((256, 1, 4), np.uint8)
        lut256[: len(lut), 0] = lut
        colours = cv2.LUT(cv2.merge([row8, row8, row8, row8]), lut256).view(np.uint32)[..., 0]
    else:
        colours = np.take(lut32, row)
    packed = np.where(row == 1, ground.view(np.uint32)[..., 0], colours)
    img = cv2.cvtColor(packed.view(np.uint8).reshape(H, W, 4), cv2.COLOR_RGBA2RGB)

    true_depth = np.zeros((H, W), np.float32)
    np.divide(1.0, w, out=true_depth, where=w > 0)
    c_lut = np.concatenate([[0.0, abs(float(n_ground @ T_cw[:3, 3]))], plane_c, plane_c[tops]])
    if small:
        c256 = np.zeros(256, np.float32)
        c256[: len(c_lut)] = c_lut
        cos_inc = w * cv2.LUT(row8, c256)
    else:
        cos_inc = w * np.take(c_lut.astype(np.float32), row)
    cos_inc /= _ray_norm(W, H, K.fx, K.fy, K.cx, K.cy)

    rgb = _expose_and_noise(img, overexposure, seed)
    depth = _d435(true_depth, cos_inc, seed)
    if not labels:
        return Frame(rgb, depth, true_depth, np.empty((0, 0), np.int32), np.empty((0, 0), bool))
    owner = np.concatenate([[-1, -1], np.where(ms < n_bricks, ms, -1), ms[tops]]).astype(np.int32)
    is_patch = np.zeros(len(owner), bool)
    is_patch[2 + n_faces :] = True
    return Frame(rgb, depth, true_depth, np.take(owner, row), np.take(is_patch, row))


def render_rgbd(
    scene: Scene,
    T_world_cam: np.ndarray,
    K: Intrinsics,
    seed: int = 0,
    overexposure: float = 0.0,
    exact: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """(rgb uint8 HxWx3, depth float32 HxW metres with 0 = hole) seen from T_world_cam."""
    f = render(scene, T_world_cam, K, seed, overexposure, exact=exact, labels=False)
    return f.rgb, f.depth


_FACE_NORMALS = np.array(
    [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]]
)


def _patch_cam(T_cw: np.ndarray, T_wb: np.ndarray, size: np.ndarray) -> np.ndarray:
    hx, hy, hz = 0.5 * PATCH_SIZE[0], 0.5 * PATCH_SIZE[1], 0.5 * size[2]
    local = np.array([[-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]])
    T = T_cw @ T_wb
    return local @ T[:3, :3].T + T[:3, 3]


@lru_cache(maxsize=4)
def _pool(height: int, width: int, channels: int, kind: str) -> np.ndarray:
    """A fixed block of noise a little larger than the image; frames read seed-shifted windows.

    Drawing 2.7 M fresh Gaussians per frame would cost more than rendering the frame.
    """
    rng = np.random.default_rng([height, width, channels, len(kind)])
    shape = (height + _POOL_PAD, width + _POOL_PAD, channels)
    if kind == "normal":
        return rng.standard_normal(shape, dtype=np.float32)
    return rng.random(shape, dtype=np.float32)


_POOL_PAD = 97


def _window(pool: np.ndarray, seed: int, height: int, width: int, salt: int) -> np.ndarray:
    k = (int(seed) * 7919 + salt * 104729) % (_POOL_PAD * _POOL_PAD)
    dy, dx = divmod(k, _POOL_PAD)
    return pool[dy : dy + height, dx : dx + width]


def _expose_and_noise(img: np.ndarray, overexposure: float, seed: int) -> np.ndarray:
    h, w = img.shape[:2]
    up, down = _rgb_noise(h, w)
    # Two saturating uint8 adds instead of a float round trip over 2.7 M values.
    out = cv2.subtract(cv2.add(img, _window(up, seed, h, w, 1)), _window(down, seed, h, w, 1))
    if overexposure > 0:
        # Exposure too long: everything brighter and whites (patches) clip, after the noise,
        # as a real sensor's ADC clips.
        gain = 1.0 + 2.5 * overexposure
        out = cv2.convertScaleAbs(out, alpha=gain, beta=60.0 * overexposure)
    return out


@lru_cache(maxsize=4)
def _rgb_noise(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    n = np.rint(_pool(height, width, 3, "normal") * RGB_NOISE_SIGMA)
    return np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)


@lru_cache(maxsize=4)
def _hole_pools(height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel thresholds drawn once: grazing-angle cut, edge-hole chance, speckle."""
    u = _pool(height, width, 1, "uniform")[..., 0]
    # Grazing: a hole with probability clip((0.2 - cos) / 0.15), i.e. where cos < 0.2 - 0.15 u.
    return (0.2 - 0.15 * u).astype(np.float32), u < 0.7, u > 0.997


def _d435(true_depth: np.ndarray, cos_inc: np.ndarray, seed: int) -> np.ndarray:
    z = true_depth
    h, w = z.shape
    noise = _window(_pool(h, w, 1, "normal"), seed, h, w, 2)[..., 0]
    graze, edge_ok, speck = (_window(p, seed, h, w, 3) for p in _hole_pools(h, w))
    sigma = cv2.multiply(z, z, scale=0.0025)
    sigma += 0.001
    depth = cv2.multiply(noise, sigma)
    depth += z
    # Edges: the stereo matcher fails where neighbours are far apart in depth.
    grad = cv2.morphologyEx(z, cv2.MORPH_GRADIENT, _K3)
    edge = cv2.scaleAdd(z, -0.04, grad) > 0.02  # grad > 0.02 + 0.04 z
    edge = cv2.dilate(edge.view(np.uint8), _K3).view(bool)
    hole = cv2.inRange(z, DEPTH_RANGE[0], DEPTH_RANGE[1]) == 0
    hole |= edge & edge_ok
    hole |= cos_inc < graze
    hole |= speck
    np.copyto(depth, 0.0, where=hole)
    return depth


_K3 = np.ones((3, 3), np.uint8)
