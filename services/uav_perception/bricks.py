"""Brick detection on the patch mask: four-corner contours, corner checks, colour, PnP.

A patch candidate is a contour that simplifies to exactly four corners. Each corner
must have a patch pixel on the inside and a strongly saturated pixel on the outside at
d = 4 px; the outside pixels are classified independently into the brick colours and
must all agree (Lenz et al. 2020). A PnP solve on the four corners gives the brick's
6D pose, with the patch's longer image side taken as its longer side in 3D. The
vocabulary's patch is square, so there the long axis is read from where the coloured
brick body extends further beyond the patch.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import cv2
import numpy as np

from services.uav_perception import ippe
from services.uav_perception.camera import CameraModel
from services.uav_perception.contours import _NEXT, _PREV, find_quads
from services.vocab import BRICK_HEIGHT, PATCH_SIZE, BrickType

# OpenCV hue (0-179) intervals of the brick colours; red wraps around 0.
HUE_RANGES: dict[BrickType, tuple[tuple[int, int], ...]] = {
    BrickType.RED: ((0, 7), (165, 180)),
    BrickType.ORANGE: ((8, 33), ()),  # over-exposed orange drifts to yellow (H ~ 28)
    BrickType.GREEN: ((38, 88), ()),
    BrickType.BLUE: ((95, 132), ()),
}


@dataclass(frozen=True)
class BrickParams:
    probe_distance: float = 4.0  # d, full-resolution px
    min_saturation: int = 110  # an "outside" pixel must be at least this saturated
    min_value: int = 45
    min_area: float = 12.0  # segmentation px^2 (a 16 cm patch at 8 m is ~80)
    max_area_frac: float = 0.2  # of the segmentation image
    approx_eps: float = 0.06  # contour simplification, fraction of the perimeter
    min_fill: float = 0.8  # contour area / quadrilateral area
    border: int = 2  # segmentation px: contours touching the border are cut patches
    patch_size: tuple[float, float] = PATCH_SIZE  # (x along the brick, y), metres
    patch_height: float = BRICK_HEIGHT / 2  # patch plane above the brick origin
    pixel_sigma: float = 0.7  # corner noise, full-resolution px, for the covariance
    end_brightness: float = 0.85  # of the top face's value: brighter is top face, not side
    max_tilt_deg: float = 35.0  # a patch tilted further from "up" is not a lying brick


@dataclass
class BrickDetection:
    type: BrickType
    corners: np.ndarray  # (4, 2) full-res px; corner 0 -> 1 runs along the brick's x axis
    T_cam_brick: np.ndarray  # 4x4
    reproj_px: float
    cov_cam: np.ndarray  # 3x3 position covariance in the camera frame, m^2
    yaw_sigma: float  # rad, about the brick's z axis


def _hue_lut() -> np.ndarray:
    lut = np.full(256, -1, np.int8)
    for i, ranges in enumerate(HUE_RANGES.values()):
        for r in ranges:
            if r:
                lut[r[0] : r[1] + 1] = i
    return lut


_HUE_LUT = _hue_lut()
_TYPES = list(HUE_RANGES)


def classify_colours(hsv: np.ndarray, params: BrickParams) -> np.ndarray:
    """Index into HUE_RANGES of each (N, 3) HSV pixel's brick colour; -1 = none."""
    hsv = np.asarray(hsv).reshape(-1, 3)
    cls = _HUE_LUT[hsv[:, 0]].astype(np.int16)
    cls[(hsv[:, 1] < params.min_saturation) | (hsv[:, 2] < params.min_value)] = -1
    return cls


def classify_colour(hsv: np.ndarray, params: BrickParams) -> BrickType | None:
    """The brick colour of one HSV pixel, or None when it is not a saturated brick colour."""
    i = int(classify_colours(np.asarray(hsv, np.uint8), params)[0])
    return None if i < 0 else _TYPES[i]


def _sample_hsv(rgb: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """HSV of the pixel at each full-resolution point; (N, 3) uint8.

    One pixel, not a window: a 2 cm brick margin is 2-3 px wide at 8 m, and a window
    would mix in the sand. Points off the image come back black (failing every test).
    """
    h, w = rgb.shape[:2]
    p = np.rint(pts).astype(np.intp)
    ok = (p[:, 0] >= 1) & (p[:, 0] < w - 1) & (p[:, 1] >= 1) & (p[:, 1] < h - 1)
    q = np.where(ok[:, None], p, 1)
    px = rgb[q[:, 1], q[:, 0]]
    px[~ok] = 0
    return cv2.cvtColor(px[:, None, :], cv2.COLOR_RGB2HSV).reshape(-1, 3)


def _mask_at(mask: np.ndarray, pts_full: np.ndarray, scale: float) -> np.ndarray:
    h, w = mask.shape
    p = np.rint((pts_full + 0.5) / scale - 0.5).astype(np.intp)
    ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    q = np.where(ok[:, None], p, 0)
    return ok & (mask[q[:, 1], q[:, 0]] > 0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def check_quads(
    rgb: np.ndarray, mask: np.ndarray, scale: float, corners: np.ndarray, params: BrickParams
) -> tuple[np.ndarray, list[str | None], np.ndarray]:
    """Corner checks for M quadrilaterals (M, 4, 2) at once.

    Returns the colour index per quad (-1 = rejected), the reason per quad, and the quads
    rolled so that side 0 -> 1 runs along the brick's long axis.
    """
    m = len(corners)
    d = params.probe_distance
    side_vec = corners[:, _NEXT] - corners  # side i runs from corner i to corner i+1
    side = np.linalg.norm(side_vec, axis=2)  # (M, 4)
    inward = _unit(corners.mean(axis=1, keepdims=True) - corners)
    prev_dir = _unit(corners - corners[:, _PREV])
    next_dir = _unit(corners - corners[:, _NEXT])
    # Outside: along the diagonal first, then along either side's extension, so a thin
    # brick margin beside the patch (2 cm on the short side) still counts at 8 m.
    outside = np.stack([corners - d * inward, corners + d * prev_dir, corners + d * next_dir], 1)
    # Square patch: the brick body reaches further beyond the patch at its ends; probe
    # outward from each side's middle at 22 % and 33 % of the patch side.
    mids = 0.5 * (corners + corners[:, _NEXT])
    out_dir = _unit(mids - corners.mean(axis=1, keepdims=True))
    mean_side = side.mean(axis=1)[:, None, None, None]
    ends = (
        mids[:, None] + np.array([0.22, 0.33])[None, :, None, None] * mean_side * out_dir[:, None]
    )
    pts = np.concatenate([outside.reshape(-1, 2), ends.reshape(-1, 2)])
    hsv = _sample_hsv(rgb, pts)
    cls = classify_colours(hsv, params)
    cls_out = cls[: m * 12].reshape(m, 3, 4)
    cls_end = cls[m * 12 :].reshape(m, 2, 4)
    v_out = hsv[: m * 12, 2].reshape(m, 3, 4).astype(np.float64)
    v_end = hsv[m * 12 :, 2].reshape(m, 2, 4).astype(np.float64)
    inside = _mask_at(mask, (corners + d * inward).reshape(-1, 2), scale).reshape(m, 4)

    has = cls_out >= 0
    # The colours seen at every one of the four corners (a probe may hit sand beside a
    # thin margin, which reads orange-ish): agreement means one colour at all corners.
    at_corner = np.stack([(cls_out == k).any(axis=1) for k in range(len(_TYPES))], 1)  # (M,T,4)
    everywhere = at_corner.all(axis=2)  # (M, T)
    colour = np.where(everywhere.sum(axis=1) == 1, everywhere.argmax(axis=1), -1)
    reasons: list[str | None] = [None] * m
    for i in range(m):
        if not inside[i].all():
            reasons[i] = "corner_not_patch_inside"
        elif not has[i].any(axis=0).all():
            reasons[i] = "corner_not_saturated_outside"
        elif colour[i] < 0:
            reasons[i] = "colour_disagree"
    colour[[r is not None for r in reasons]] = -1

    longer_02 = side[:, 0] + side[:, 2] >= side[:, 1] + side[:, 3]
    px, py = params.patch_size
    if abs(px - py) > 0.1 * max(px, py):
        side02_is_x = longer_02 == (px > py)
    else:
        # A brick's vertical side face, seen obliquely near the image edge, has the brick's
        # colour too but is shaded: only pixels nearly as bright as the top face count.
        match = cls_out == colour[:, None, None]
        top_v = (v_out * match).sum(axis=(1, 2)) / np.maximum(match.sum(axis=(1, 2)), 1)
        bright = v_end >= params.end_brightness * top_v[:, None, None]
        score = ((cls_end == colour[:, None, None]) & bright).sum(axis=1)  # hits beyond each side
        ends_13, ends_02 = score[:, 1] + score[:, 3], score[:, 0] + score[:, 2]
        side02_is_x = np.where(ends_13 == ends_02, longer_02, ends_13 > ends_02)
    ordered = np.where(side02_is_x[:, None, None], corners, corners[:, _NEXT])
    return colour, reasons, ordered


def _order_quads(corners: np.ndarray) -> np.ndarray:
    """(M, 4, 2) corners in the winding of the patch model seen from above (negative
    image area, with y down)."""
    x, y = corners[..., 0], corners[..., 1]
    area = np.sum(x * y[:, _NEXT] - x[:, _NEXT] * y, axis=1)
    return np.where((area < 0)[:, None, None], corners, corners[:, ::-1])


def estimate_poses(
    corners: np.ndarray,
    cam: CameraModel,
    params: BrickParams,
    up_cam: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Planar PnP (IPPE, batched) for (M, 4, 2) corners ordered as the patch model.

    IPPE has two solutions; both must be in front of the camera with the patch facing
    it. A small, distant patch often fits both about equally well, so when the camera's
    "up" direction is known (`up_cam`, from the UAV attitude), the solution whose patch
    lies level wins among those fitting within twice the best error (bricks lie flat),
    and a patch tilted more than max_tilt_deg is not level. Without it, the lower error
    wins. Returns T_cam_brick (M, 4, 4), RMS reprojection error (M,) in px, validity (M,)
    and levelness (M,).
    """
    m = len(corners)
    a, b = params.patch_size[0] / 2, params.patch_size[1] / 2
    obj = np.array([[a, b], [-a, b], [-a, -b], [a, -b]], np.float64)
    if cam.dist:
        K = cam.matrix()
        norm = cv2.undistortPoints(corners.reshape(-1, 1, 2), K, cam.dist_coeffs()).reshape(m, 4, 2)
    else:
        norm = (corners - [cam.cx, cam.cy]) / [cam.fx, cam.fy]
    H, ok = ippe.homographies(obj, norm)
    Rs, ts, es = [], [], []
    for R in ippe.ippe_rotations(H):
        t = ippe.translations(R, obj, norm)
        e = ippe.reprojection_rms(R, t, obj, norm)
        good = ok & (t[:, 2] > 0) & (R[:, 2, 2] < 0) & np.isfinite(e)
        Rs.append(R), ts.append(t), es.append(np.where(good, e, np.inf))
    err = np.minimum(es[0], es[1])
    if up_cam is None:
        pick = es[1] < es[0]
        level = np.ones(m, bool)
    else:
        up = np.asarray(up_cam, float) / np.linalg.norm(up_cam)
        cos = [R[:, :, 2] @ up for R in Rs]
        tol = err * 2 + 0.5 / cam.fx
        fits = [e <= tol for e in es]
        pick = fits[1] & (~fits[0] | (cos[1] > cos[0]))
        level = np.where(pick, cos[1], cos[0]) >= np.cos(np.deg2rad(params.max_tilt_deg))
    R = np.where(pick[:, None, None], Rs[1], Rs[0])
    t = np.where(pick[:, None], ts[1], ts[0])
    err = np.where(pick, es[1], es[0])
    T = np.tile(np.eye(4), (m, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = t - params.patch_height * R[:, :, 2]  # brick origin below the patch
    return T, err * 0.5 * (cam.fx + cam.fy), np.isfinite(err), level


def pose_covariances(
    T_cam_brick: np.ndarray, corners: np.ndarray, cam: CameraModel, params: BrickParams
) -> tuple[np.ndarray, np.ndarray]:
    """First-order position covariances (M, 3, 3) in the camera frame, and yaw sigmas (M,).

    Lateral: the corner noise at the patch's range; range: from the apparent size.
    """
    z = np.maximum(T_cam_brick[:, 2, 3], 0.1)
    f = 0.5 * (cam.fx + cam.fy)
    side = np.maximum(np.linalg.norm(corners[:, _NEXT] - corners, axis=2).mean(axis=1), 1.0)
    sp = params.pixel_sigma / 2.0  # four corners average the noise
    cov = np.zeros((len(z), 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = (z * sp / f) ** 2
    cov[:, 2, 2] = (z * sp * 1.41 / side) ** 2
    return cov, 1.41 * params.pixel_sigma / side


def detect_bricks(
    rgb: np.ndarray,
    mask: np.ndarray,
    scale: float,
    cam: CameraModel,
    params: BrickParams = BrickParams(),
    reasons: Counter[str] | None = None,
    up_cam: np.ndarray | None = None,
) -> tuple[list[BrickDetection], list[np.ndarray]]:
    """Detections, and the rejected candidate quads (full-res px) for drawing.

    `up_cam`: the world's up direction in the camera frame, if the attitude is known.
    """
    reasons = Counter() if reasons is None else reasons
    quads = find_quads(mask, params, reasons)
    if len(quads) == 0:
        return [], []
    corners = _order_quads((quads + 0.5) * scale - 0.5)
    colour, why, ordered = check_quads(rgb, mask, scale, corners, params)
    T, err, valid, level = estimate_poses(ordered, cam, params, up_cam)
    covs, yaw_sigmas = pose_covariances(T, ordered, cam, params)
    found, rejected = [], []
    for i in range(len(corners)):
        if colour[i] < 0:
            reasons[why[i] or "rejected"] += 1
            rejected.append(corners[i])
        elif not valid[i]:
            reasons["pnp_failed"] += 1
            rejected.append(corners[i])
        elif not level[i]:
            reasons["patch_not_level"] += 1
            rejected.append(corners[i])
        else:
            found.append(
                BrickDetection(
                    _TYPES[int(colour[i])],
                    ordered[i],
                    T[i],
                    float(err[i]),
                    covs[i],
                    float(yaw_sigmas[i]),
                )
            )
    return found, rejected
