"""A z-buffer rasteriser for boxes on a ground plane, with OpenCV polygon fills.

It gives what ray casting every pixel gives (the surface hit first by each pixel-centre ray)
at a fraction of the cost: inverse depth is affine in pixel coordinates over a planar face, so
each face is one `fillConvexPoly` plus one affine ramp over its bounding box.
Camera frame is OpenCV's: x right, y down, z forward; pixel (u, v) has its centre at (u, v).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from services.sim.geometry import BOX_FACE_NORMALS, BOX_FACES, UNIT_CORNERS

NEAR = 0.05  # m
SHIFT = 2  # fixed-point bits for sub-pixel polygon vertices
_SCALE = float(1 << SHIFT)


@dataclass
class Raster:
    face_id: np.ndarray  # (H, W) int16: -1 sky, 0 ground, k > 0 = row k of the face table
    inv_depth: np.ndarray  # (H, W) float32 1/z, 0 where nothing was hit


def plane_ramp(n: np.ndarray, p: np.ndarray, K: np.ndarray) -> tuple[float, float, float]:
    """(A, B, C) with 1/z = A u + B v + C on the plane through p with normal n (camera frame)."""
    c = float(n @ p)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    a = n[0] / fx / c
    b = n[1] / fy / c
    return a, b, (n[2] - n[0] * cx / fx - n[1] * cy / fy) / c


def clip_near(poly: np.ndarray, near: float = NEAR) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex 3-D polygon to z >= near."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    uv = points[:, :2] / points[:, 2:3]
    return uv * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])


def _fill(
    poly_uv: np.ndarray, width: int, height: int, exact: bool = True
) -> tuple[np.ndarray, int, int] | None:
    """Mask of the pixels whose centres lie inside a convex polygon, over its bounding box
    clipped to the image, and the box origin.

    OpenCV fills the pixels whose centres lie within about half a pixel of the polygon, so with
    `exact` the mask's outer ring is re-tested against the edges (pixel-centre coverage, what
    ray casting gives); without it outlines grow by up to half a pixel. The polygon has a
    handful of vertices: plain floats are faster than numpy calls for its bookkeeping.
    """
    us, vs = poly_uv[:, 0].tolist(), poly_uv[:, 1].tolist()
    ulo, uhi, vlo, vhi = min(us), max(us), min(vs), max(vs)
    if uhi < -1 or vhi < -1 or ulo > width or vlo > height:
        return None
    if ulo < -width or vlo < -height or uhi > 2 * width or vhi > 2 * height:
        # A polygon reaching far outside the image (seen up close, or a long box cut at the
        # near plane) would give a huge bounding box: cut it to the image first.
        poly_uv = _clip_rect(poly_uv, -1.0, -1.0, width, height)
        if len(poly_uv) < 3:
            return None
        us, vs = poly_uv[:, 0].tolist(), poly_uv[:, 1].tolist()
        ulo, uhi, vlo, vhi = min(us), max(us), min(vs), max(vs)
    x0, x1 = max(math.floor(ulo), 0), min(math.ceil(uhi) + 1, width)
    y0, y1 = max(math.floor(vlo), 0), min(math.ceil(vhi) + 1, height)
    if x0 >= x1 or y0 >= y1:
        return None
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    pts = np.empty((len(us), 2), np.int32)
    pts[:, 0] = [round((u - x0) * _SCALE) for u in us]
    pts[:, 1] = [round((v - y0) * _SCALE) for v in vs]
    cv2.fillConvexPoly(mask, pts, 1, lineType=cv2.LINE_8, shift=SHIFT)
    ring = cv2.subtract(
        mask, cv2.erode(mask, _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    )
    ys, xs = np.nonzero(ring)
    if len(xs):
        n = len(us)
        area = sum(us[i] * vs[(i + 1) % n] - us[(i + 1) % n] * vs[i] for i in range(n))
        sign = 1.0 if area >= 0 else -1.0
        pu = np.array(us)[:, None] - x0
        pv = np.array(vs)[:, None] - y0
        eu = np.array(us[1:] + us[:1])[:, None] - x0 - pu
        ev = np.array(vs[1:] + vs[:1])[:, None] - y0 - pv
        outside = ((eu * (ys - pv) - ev * (xs - pu)) * sign < 0).any(axis=0)
        mask[ys[outside], xs[outside]] = 0
    return mask, x0, y0


_KERNEL = np.ones((3, 3), np.uint8)


def _clip_rect(poly: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a 2-D polygon to an axis-aligned rectangle."""
    for axis, bound, keep_above in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        if len(poly) == 0:
            break
        d = poly[:, axis] - bound
        if not keep_above:
            d = -d
        out = []
        n = len(poly)
        for i in range(n):
            a, b, da, db = poly[i], poly[(i + 1) % n], d[i], d[(i + 1) % n]
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):
                out.append(a + (b - a) * (da / (da - db)))
        poly = np.array(out).reshape(-1, 2)
    return poly


def box_faces_cam(T_cam_world: np.ndarray, poses: np.ndarray, sizes: np.ndarray):
    """Corners (M, 6, 4, 3) and outward normals (M, 6, 3) of every box face in the camera frame,
    and the boxes' 8 corners (M, 8, 3)."""
    R = T_cam_world[:3, :3] @ poses[:, :3, :3]  # (M, 3, 3)
    t = T_cam_world[:3, :3] @ poses[:, :3, 3].T + T_cam_world[:3, 3:4]  # (3, M)
    local = UNIT_CORNERS[None] * sizes[:, None, :]  # (M, 8, 3)
    corners = np.einsum("mij,mkj->mki", R, local) + t.T[:, None, :]
    normals = np.einsum("mij,fj->mfi", R, BOX_FACE_NORMALS)
    return corners[:, BOX_FACES], normals, corners


def in_view(corners: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(M,) conservative test that a box with camera-frame corners (M, k, 3) may be in the image."""
    z = corners[..., 2]
    front = z > NEAR
    any_front = front.any(axis=1)
    all_front = front.all(axis=1)
    zs = np.where(front, z, 1.0)
    u = K[0, 0] * corners[..., 0] / zs + K[0, 2]
    v = K[1, 1] * corners[..., 1] / zs + K[1, 2]
    outside = (
        (u.max(axis=1) < -1)
        | (u.min(axis=1) > width)
        | (v.max(axis=1) < -1)
        | (v.min(axis=1) > height)
    )
    # A box that straddles the near plane is kept: its projection is unbounded.
    return any_front & ~(all_front & outside)


class ZBuffer:
    """Accumulates faces front-to-back-agnostically; the nearest surface wins per pixel."""

    def __init__(self, K: np.ndarray, width: int, height: int, exact: bool = True) -> None:
        self.K, self.width, self.height, self.exact = K, width, height, exact
        self.face_id = np.full((height, width), -1, np.int16)  # ids stay below 32767
        self.inv_depth = np.zeros((height, width), np.float32)
        self._u = np.arange(width, dtype=np.float32)
        self._v = np.arange(height, dtype=np.float32)

    def ground(self, n: np.ndarray, p: np.ndarray) -> None:
        """The infinite ground plane (face id 0) wherever a pixel ray points down at it."""
        a, b, c = plane_ramp(n, p, self.K)
        w = (a * self._u)[None, :] + (b * self._v + c)[:, None]
        u1, v1 = self.width - 1, self.height - 1
        if min(c, a * u1 + c, b * v1 + c, a * u1 + b * v1 + c) > 0:
            # 1/z is affine: positive at the four corners means the ground fills the image.
            self.inv_depth = w.astype(np.float32, copy=False)
            self.face_id = np.zeros((self.height, self.width), np.int16)
            return
        np.maximum(w, 0.0, out=self.inv_depth)
        self.face_id = (w > 0).view(np.int8).astype(np.int16)
        self.face_id -= 1

    def face(self, fid: int, poly_cam: np.ndarray, n: np.ndarray) -> None:
        """A planar convex face (camera-frame corners, outward normal) with z-test."""
        if poly_cam[:, 2].min() < NEAR:
            poly_cam = clip_near(poly_cam)
            if len(poly_cam) < 3:
                return
        a, b, c = plane_ramp(n, poly_cam[0], self.K)
        self.face_uv(fid, project(poly_cam, self.K), a, b, c)

    def face_uv(self, fid: int, uv: np.ndarray, a: float, b: float, c: float) -> None:
        """A face already projected (uv of its vertices, all in front), 1/z = a u + b v + c."""
        got = _fill(uv, self.width, self.height, self.exact)
        if got is None:
            return
        mask, x0, y0 = got
        h, w = mask.shape
        ramp = (a * self._u[x0 : x0 + w])[None, :] + (b * self._v[y0 : y0 + h] + c)[:, None]
        wb = self.inv_depth[y0 : y0 + h, x0 : x0 + w]
        sel = mask.view(bool) & (ramp > wb)
        np.copyto(wb, ramp, where=sel)
        np.copyto(self.face_id[y0 : y0 + h, x0 : x0 + w], fid, where=sel)

    def faces(
        self,
        fids: np.ndarray,
        polys: np.ndarray,
        normals: np.ndarray,
        owner: np.ndarray | None = None,
        corners: np.ndarray | None = None,
    ) -> None:
        """Many faces: (F,) ids, (F, 4, 3) camera-frame corners, (F, 3) normals.

        With `owner` (F,) box index per face (faces grouped by box) and `corners` (M, 8, 3),
        boxes wholly in front of the camera are drawn with one silhouette each (`box`); faces
        cut by the near plane take the per-face path. Ramps are computed for all at once.
        """
        if len(fids) == 0:
            return
        K = self.K
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        c = np.einsum("fi,fi->f", normals, polys[:, 0])
        a = normals[:, 0] / fx / c
        b = normals[:, 1] / fy / c
        cc = (normals[:, 2] - normals[:, 0] * cx / fx - normals[:, 1] * cy / fy) / c
        ramps = np.stack([a, b, cc], axis=1)
        if owner is not None and corners is not None:
            box_front = corners[..., 2].min(axis=1) >= NEAR
            z = np.where(box_front[:, None], corners[..., 2], 1.0)
            cuv = np.stack([fx * corners[..., 0] / z + cx, fy * corners[..., 1] / z + cy], -1)
            starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
            ends = np.r_[starts[1:], len(owner)]
            for s0, s1 in zip(starts.tolist(), ends.tolist(), strict=True):
                m = int(owner[s0])
                if box_front[m]:
                    self.box(fids[s0:s1].tolist(), cuv[m], ramps[s0:s1])
                else:
                    for k in range(s0, s1):
                        self.face(int(fids[k]), polys[k], normals[k])
            return
        front = polys[..., 2].min(axis=1) >= NEAR
        z = np.where(front[:, None], polys[..., 2], 1.0)
        uv = np.stack([fx * polys[..., 0] / z + cx, fy * polys[..., 1] / z + cy], axis=-1)
        for k in range(len(fids)):
            if front[k]:
                self.face_uv(int(fids[k]), uv[k], *ramps[k].tolist())
            else:
                self.face(int(fids[k]), polys[k], normals[k])

    def box(self, fids: list[int], corners_uv: np.ndarray, ramps: np.ndarray) -> None:
        """A whole convex box at once: its front faces `fids` with depth ramps (k, 3) and its 8
        projected corners (all in front of the camera).

        One fill of the silhouette instead of one per face: inside it, the face a pixel ray
        enters through is the front face whose plane it meets last (Cyrus-Beck), i.e. the
        smallest inverse depth among the front faces' ramps.
        """
        hull = cv2.convexHull(corners_uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        got = _fill(hull, self.width, self.height, self.exact)
        if got is None:
            return
        mask, x0, y0 = got
        h, w = mask.shape
        us, vs = self._u[x0 : x0 + w], self._v[y0 : y0 + h]
        a, b, c = ramps[0]
        best = (a * us)[None, :] + (b * vs + c)[:, None]
        ids: np.ndarray | int = fids[0]
        for k in range(1, len(fids)):
            a, b, c = ramps[k]
            wk = (a * us)[None, :] + (b * vs + c)[:, None]
            closer = wk < best
            if isinstance(ids, int):
                ids = np.full(best.shape, ids, np.int16)
            np.copyto(best, wk, where=closer)
            np.copyto(ids, fids[k], where=closer)
        wb = self.inv_depth[y0 : y0 + h, x0 : x0 + w]
        sel = mask.view(bool) & (best > wb)
        np.copyto(wb, best, where=sel)
        np.copyto(self.face_id[y0 : y0 + h, x0 : x0 + w], ids, where=sel)

    def decal(self, fid: int, under: int, poly_cam: np.ndarray) -> None:
        """Relabel the pixels of face `under` that fall inside a coplanar polygon (a patch)."""
        if poly_cam[:, 2].min() < NEAR:
            poly_cam = clip_near(poly_cam)
            if len(poly_cam) < 3:
                return
        got = _fill(project(poly_cam, self.K), self.width, self.height, self.exact)
        if got is None:
            return
        mask, x0, y0 = got
        h, w = mask.shape
        ids = self.face_id[y0 : y0 + h, x0 : x0 + w]
        np.copyto(ids, fid, where=mask.view(bool) & (ids == under))

    def result(self) -> Raster:
        return Raster(self.face_id, self.inv_depth)
