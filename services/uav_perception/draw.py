"""Pictures a person can check, one per stage (OpenCV drawing, BGR PNGs)."""

from __future__ import annotations

import cv2
import numpy as np

from services.uav_perception.camera import CameraModel
from services.uav_perception.gripper_marker import MarkerParams
from services.uav_perception.pipeline import FrameResult
from services.uav_perception.wall import WallEstimate, transform_model, w_model

ORANGE, BLUE, YELLOW = (0, 140, 255), (255, 90, 0), (0, 230, 255)


def _bgr(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    cv2.rectangle(img, (0, 0), (img.shape[1], 34), (0, 0, 0), -1)
    cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
    return img


def paint_marker(
    rgb: np.ndarray, T_cam_marker: np.ndarray, cam: CameraModel, params: MarkerParams
) -> np.ndarray:
    """Draw the gripper plate (grey) with its ArUco marker into an image (for pictures/tests)."""
    out = rgb.copy()
    R, t = T_cam_marker[:3, :3], T_cam_marker[:3, 3]
    plate = params.outline[params.outline[:, 2] == 0]
    uv = cv2.projectPoints(plate, cv2.Rodrigues(R)[0], t, cam.matrix(), cam.dist_coeffs())[0]
    cv2.fillConvexPoly(out, cv2.convexHull(uv.reshape(-1, 2).astype(np.int32)), (90, 90, 95))
    side = 240
    tag = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(params.dictionary), params.marker_id, side
    )
    quiet = np.full((2 * side, 2 * side), 255, np.uint8)
    quiet[side // 2 : side // 2 + side, side // 2 : side // 2 + side] = tag
    h = params.marker_length
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)
    uv = cv2.projectPoints(obj, cv2.Rodrigues(R)[0], t, cam.matrix(), cam.dist_coeffs())[0]
    src = np.array([[0, 0], [2 * side, 0], [2 * side, 2 * side], [0, 2 * side]], np.float32)
    H = cv2.getPerspectiveTransform(src, uv.reshape(4, 2).astype(np.float32))
    size = (out.shape[1], out.shape[0])
    warped = cv2.warpPerspective(quiet, H, size)
    inside = cv2.warpPerspective(np.ones_like(quiet), H, size) > 0
    out[inside] = warped[inside][:, None]
    return out


def draw_gripper(rgb: np.ndarray, res: FrameResult, cam: CameraModel) -> np.ndarray:
    img = _bgr(rgb)
    if res.ignore is not None:
        over = img.copy()
        over[res.ignore > 0] = YELLOW
        img = cv2.addWeighted(img, 0.6, over, 0.4, 0)
    if res.T_cam_gripper is not None:
        T = res.T_cam_gripper
        cv2.drawFrameAxes(
            img, cam.matrix(), cam.dist_coeffs(), cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], 0.1, 3
        )
    return _label(img, "1 gripper marker: pose axes, masked pixels in yellow")


def draw_segmentation(res: FrameResult) -> np.ndarray:
    seg = res.segmentation
    if seg is None:
        return _label(np.zeros((360, 640, 3), np.uint8), "2 patches: frame skipped")
    img = cv2.cvtColor(seg.mask, cv2.COLOR_GRAY2BGR)
    img = cv2.resize(img, None, fx=seg.scale, fy=seg.scale, interpolation=cv2.INTER_NEAREST)
    return _label(img, f"2 white-patch segmentation (half res, box filter {seg.kernel} px)")


def draw_detections(rgb: np.ndarray, res: FrameResult, cam: CameraModel) -> np.ndarray:
    img = _bgr(rgb)
    for q in res.rejected:
        cv2.polylines(img, [np.rint(q).astype(np.int32)], True, BLUE, 2)
    for d in res.detections:
        cv2.polylines(img, [np.rint(d.corners).astype(np.int32)], True, ORANGE, 2)
        c = tuple(int(v) for v in d.corners.mean(axis=0))
        r, g, b = d.type.rgb
        cv2.circle(img, c, 6, (b, g, r), -1)
        cv2.circle(img, c, 6, (255, 255, 255), 1)
        T = d.T_cam_brick
        cv2.drawFrameAxes(
            img, cam.matrix(), cam.dist_coeffs(), cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], 0.15, 2
        )
    return _label(
        img,
        f"3 bricks: {len(res.detections)} verified (orange), {len(res.rejected)} rejected (blue)",
    )


def _topdown(pts_list: list[np.ndarray], size: int = 800, pad: float = 1.0):
    allp = np.concatenate([p.reshape(-1, 2) for p in pts_list if len(p)])
    lo, hi = allp.min(axis=0) - pad, allp.max(axis=0) + pad
    s = (size - 40) / max(float((hi - lo).max()), 1e-6)

    def px(p: np.ndarray) -> np.ndarray:
        q = (np.asarray(p).reshape(-1, 2) - lo) * s + 20
        q[:, 1] = size - q[:, 1]  # world y up
        return np.rint(q).astype(np.int32)

    return np.full((size, size, 3), 255, np.uint8), px


def draw_tracks(tracks, truth: list[tuple[np.ndarray, tuple[int, int, int]]]) -> np.ndarray:
    """Top view: true brick centres (rings), confirmed tracks (dots + 3-sigma ellipses)."""
    pts = [np.array([p[:2] for p, _ in truth])] + [np.array([t.position[:2] for t in tracks])]
    img, px = _topdown(pts)
    for p, rgb in truth:
        cv2.circle(img, tuple(px(p[:2])[0]), 9, rgb[::-1], 2)
    for t in tracks:
        c = tuple(px(t.position[:2])[0])
        cv2.circle(img, c, 4, (0, 0, 0), -1)
        w, v = np.linalg.eigh(t.cov[:2, :2])
        scale = px(np.array([1.0, 0.0]))[0, 0] - px(np.array([0.0, 0.0]))[0, 0]
        axes = tuple(int(max(1, 3 * np.sqrt(max(e, 0)) * scale)) for e in w)
        ang = float(np.degrees(np.arctan2(-v[1, 1], v[0, 1])))
        cv2.ellipse(img, c, axes[::-1], ang, 0, 360, (0, 0, 200), 1)
    return _label(img, f"4 tracking: {len(tracks)} confirmed tracks (dots, 3 sigma), truth (rings)")


def draw_wall(est: WallEstimate, truth_segments, cam_xy: np.ndarray) -> np.ndarray:
    """Top view: wall points in the band, RANSAC faces, estimated and true W."""
    truth = np.array([[a, b] for a, b in truth_segments])
    pts = [truth.reshape(-1, 2), cam_xy.reshape(1, 2)]
    img, px = _topdown(pts)
    if est.band_points is not None:
        for p in px(est.band_points[::3]):
            cv2.circle(img, tuple(p), 1, (0, 160, 0), -1)
    for a, b in truth:
        cv2.line(img, tuple(px(a)[0]), tuple(px(b)[0]), (160, 160, 160), 6)
    for s in est.segments:
        cv2.line(img, tuple(px(s.a)[0]), tuple(px(s.b)[0]), (0, 0, 255), 2)
    if est.pose is not None:
        for a, b in transform_model(est.pose, w_model()):
            cv2.line(img, tuple(px(a)[0]), tuple(px(b)[0]), (255, 0, 0), 1)
    cv2.circle(img, tuple(px(cam_xy)[0]), 8, (0, 0, 0), -1)
    return _label(img, "5 wall: band points (green), faces (red), W estimate (blue), truth (grey)")
