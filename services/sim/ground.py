"""The ground as the camera sees it: a sand texture locked to the world, and the L marker.

The ground is a plane, so the texture reaches the image through one homography
(`cv2.warpPerspective`); the marker's magenta strips and yellow squares are ground polygons
filled through the same projection. Objects are drawn over this layer by the z-buffer.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from services.sim.raster import NEAR, clip_near, in_view, project
from services.sim.world import Scene
from services.vocab import (
    MARKER_ARM_LENGTH,
    MARKER_ARM_WIDTH,
    MARKER_RGB,
    MARKER_SQUARE_RGB,
    MARKER_SQUARE_SIZE,
)

TEXTURE_RES = 0.04  # m per texel
TEXTURE_HALF = (26.0, 31.0)  # m, a little more than the 40 x 50 m arena


@lru_cache(maxsize=4)
def sand_texture(seed: int, rgb: tuple[int, int, int], shade: float = 1.0) -> np.ndarray:
    """A world-locked (rows = y, cols = x) sand texture; the same seed gives the same sand."""
    rng = np.random.default_rng([seed, 11])
    h = int(2 * TEXTURE_HALF[1] / TEXTURE_RES)
    w = int(2 * TEXTURE_HALF[0] / TEXTURE_RES)
    tex = np.zeros((h, w), np.float32)
    for cell, amp in ((64, 14.0), (16, 7.0), (1, 9.0)):  # blotches, ripples, grain
        small = rng.normal(0, amp, (h // cell + 2, w // cell + 2)).astype(np.float32)
        tex += cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)[:h, :w]
    out = np.asarray(rgb, np.float32)[None, None, :] + tex[..., None] * np.array([1.0, 0.95, 0.8])
    out *= shade
    return np.clip(out, 0, 255).astype(np.uint8)


def _ground_to_image(T_cw: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Homography from world ground (x, y, 1) to image pixels."""
    M = np.column_stack([T_cw[:3, 0], T_cw[:3, 1], T_cw[:3, 3]])
    return K @ M


def marker_polygons(T_world_marker: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """World-frame (N, 3) polygons of the L's two strips and its yellow squares."""
    a, wd = MARKER_ARM_LENGTH, MARKER_ARM_WIDTH
    strips_local = [
        np.array([[-wd, -wd], [a - wd, -wd], [a - wd, 0.0], [-wd, 0.0]]),  # along x
        np.array([[-wd, 0.0], [0.0, 0.0], [0.0, a - wd], [-wd, a - wd]]),  # along y
    ]
    s = MARKER_SQUARE_SIZE
    squares_local = []
    for i in range(int(round(a / s))):
        for j in range(int(round(wd / s))):
            if (i + j) % 2:
                continue
            x0, y0 = -wd + i * s, -wd + j * s  # arm along x: x in [-wd, a-wd], y in [-wd, 0]
            squares_local.append(np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]))
            if i >= int(round(wd / s)):  # arm along y, skipping the shared corner square
                squares_local.append(squares_local[-1][:, ::-1][[0, 3, 2, 1]])
    out = []
    for group in (strips_local, squares_local):
        polys = []
        for p in group:
            p3 = np.column_stack([p, np.zeros(len(p)), np.ones(len(p))])
            polys.append((p3 @ T_world_marker.T)[:, :3])
        out.append(polys)
    return out[0], out[1]


def _fill_ground_polys(img, polys_world, T_cw, K, rgb) -> None:
    pts = []
    for p in polys_world:
        pc = p @ T_cw[:3, :3].T + T_cw[:3, 3]
        if pc[:, 2].max() < NEAR:
            continue
        if pc[:, 2].min() < NEAR:
            pc = clip_near(pc)
            if len(pc) < 3:
                continue
        uv = project(pc, K)
        if (
            uv[:, 0].max() < 0
            or uv[:, 1].max() < 0
            or uv[:, 0].min() > img.shape[1]
            or uv[:, 1].min() > img.shape[0]
        ):
            continue
        pts.append(np.clip(uv * 4.0, -(2**26), 2**26).astype(np.int32))
    if pts:
        cv2.fillPoly(img, pts, rgb, lineType=cv2.LINE_AA, shift=2)


@lru_cache(maxsize=8)
def _marker_cached(key: bytes) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    T = np.frombuffer(key, np.float64).reshape(4, 4)
    strips, squares = marker_polygons(T)
    return strips, squares, np.concatenate(strips)


def ground_layer(
    scene: Scene, T_cw: np.ndarray, K: np.ndarray, width: int, height: int, shade: float
) -> np.ndarray:
    """(H, W, 3) uint8 of the ground as seen from the camera (garbage above the horizon)."""
    tex = sand_texture(scene.texture_seed, tuple(scene.ground_rgb), round(shade, 3))
    S = np.array(
        [[TEXTURE_RES, 0, -TEXTURE_HALF[0]], [0, TEXTURE_RES, -TEXTURE_HALF[1]], [0, 0, 1.0]]
    )
    # The sand is smooth at texel scale: warp at half resolution and upsample (4x cheaper).
    half = np.diag([0.5, 0.5, 1.0]) @ np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
    H = half @ _ground_to_image(T_cw, K) @ S
    border = tuple(int(shade * c) for c in scene.ground_rgb)
    small = cv2.warpPerspective(
        tex,
        H,
        ((width + 1) // 2, (height + 1) // 2),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border,
    )
    img = cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)
    if scene.ugv_marker_pose is not None:
        strips, squares, outline = _marker_cached(scene.ugv_marker_pose.tobytes())
        oc = outline @ T_cw[:3, :3].T + T_cw[:3, 3]
        if in_view(oc[None], K, width, height)[0]:
            m_rgb = tuple(int(shade * c) for c in MARKER_RGB)
            s_rgb = tuple(int(shade * c) for c in MARKER_SQUARE_RGB)
            _fill_ground_polys(img, strips, T_cw, K, m_rgb)
            _fill_ground_polys(img, squares, T_cw, K, s_rgb)
    return img
