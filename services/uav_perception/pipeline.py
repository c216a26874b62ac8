"""One camera's brick perception: input checks, gripper mask, patches, bricks, depth.

`BrickPipeline.process` never raises on bad input: a frame it cannot use comes back
with no detections and `skipped` naming why (the service counts and logs these).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from services.uav_perception.bricks import BrickDetection, BrickParams, detect_bricks
from services.uav_perception.camera import CameraModel, check_calibration
from services.uav_perception.gripper_marker import (
    GripperMarkerDetector,
    GripperPoseFilter,
    MarkerParams,
    gripper_mask,
)
from services.uav_perception.patches import PatchParams, PatchSegmentation, segment_patches


@dataclass(frozen=True)
class PipelineParams:
    patches: PatchParams = PatchParams()
    bricks: BrickParams = BrickParams()
    marker: MarkerParams = MarkerParams()
    use_marker: bool = True
    marker_every: int = 3  # frames between gripper-marker searches
    min_size: tuple[int, int] = (160, 90)  # (w, h): smaller images cannot hold a patch
    black_mean: float = 12.0  # mean brightness below this: lens cap, night, dead sensor
    saturated_frac: float = 0.995  # clipped pixels above this fraction: blinded (sand clips first)
    depth_min_valid: int = 5  # depth samples needed inside a patch to trust its range
    depth_max_ratio: float = 0.25  # refuse a depth that disagrees with PnP by more


@dataclass
class FrameResult:
    detections: list[BrickDetection] = field(default_factory=list)
    rejected: list[np.ndarray] = field(default_factory=list)  # candidate quads, full-res px
    reasons: Counter[str] = field(default_factory=Counter)  # why candidates were dropped
    skipped: str | None = None  # why the whole frame was not used
    segmentation: PatchSegmentation | None = None
    T_cam_gripper: np.ndarray | None = None
    ignore: np.ndarray | None = None  # the gripper mask that was applied


def check_image(rgb: object, params: PipelineParams) -> str | None:
    """None if `rgb` is a usable RGB uint8 image, else a short reason."""
    if not isinstance(rgb, np.ndarray):
        return "not_an_image"
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        return "wrong_shape"
    if rgb.dtype != np.uint8:
        return "wrong_dtype"
    h, w = rgb.shape[:2]
    if w < params.min_size[0] or h < params.min_size[1]:
        return "too_small"
    probe = rgb[::8, ::8]  # a sparse look is enough to tell a dead frame
    if float(probe.mean()) < params.black_mean:
        return "black"
    if float((probe.min(axis=2) >= 250).mean()) > params.saturated_frac:
        return "saturated"
    return None


_OFF = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])


def refine_with_depth(
    dets: list[BrickDetection], depth: np.ndarray, params: PipelineParams, reasons: Counter[str]
) -> None:
    """Rescale each PnP pose along its ray so the patch centre lies at the measured depth.

    PnP's range comes from the patch's apparent size, a few pixels at 8 m; the depth
    camera measures it directly. The depth is the median of 3x3 windows at the patch's
    centre and half-way to each corner; a patch with too few valid samples, or whose
    depth disagrees with PnP by more than depth_max_ratio, keeps its PnP pose.
    """
    if not dets:
        return
    h, w = depth.shape
    corners = np.stack([d.corners for d in dets])  # (M, 4, 2)
    c = corners.mean(axis=1, keepdims=True)
    pts = np.concatenate([c, c + 0.5 * (corners - c)], axis=1)  # (M, 5, 2)
    p = np.clip(np.rint(pts).astype(np.intp), 1, [w - 2, h - 2])
    z = depth[p[..., 1, None] + _OFF[:, 1], p[..., 0, None] + _OFF[:, 0]].reshape(len(dets), -1)
    z = np.where(np.isfinite(z) & (z > 0), z, np.nan)
    n_valid = np.sum(np.isfinite(z), axis=1)
    with np.errstate(all="ignore"):
        z_meas = np.nanmedian(np.where(n_valid[:, None] > 0, z, 0.0), axis=1)
    for det, n, zm in zip(dets, n_valid, z_meas, strict=True):
        if n < params.depth_min_valid:
            reasons["depth_holes"] += 1
            continue
        T = det.T_cam_brick
        up = T[:3, 2] * params.bricks.patch_height
        patch = T[:3, 3] + up
        if abs(zm - patch[2]) > params.depth_max_ratio * patch[2]:
            reasons["depth_disagrees"] += 1
            continue
        T[:3, 3] = patch * (zm / patch[2]) - up
        # Depth noise (D435: grows with range) replaces the size-based range uncertainty.
        ray = patch / np.linalg.norm(patch)
        sigma = max(0.0025 * zm * zm, 0.005)
        across = np.eye(3) - np.outer(ray, ray)
        det.cov_cam = across @ det.cov_cam @ across + sigma**2 * np.outer(ray, ray)


class BrickPipeline:
    """The per-camera pipeline with its state (the gripper marker's filtered pose)."""

    def __init__(self, cam: CameraModel | None, params: PipelineParams = PipelineParams()) -> None:
        self.cam = cam
        self.params = params
        self._marker = GripperMarkerDetector(params.marker) if params.use_marker else None
        self._filter = GripperPoseFilter(params.marker.alpha, params.marker.max_misses)
        self._frame = -1

    def process(
        self, rgb: np.ndarray, depth: np.ndarray | None = None, up_cam: np.ndarray | None = None
    ) -> FrameResult:
        """One frame; `up_cam` (world up in the camera frame) picks level PnP solutions."""
        res = FrameResult()
        self._frame += 1
        res.skipped = check_image(rgb, self.params)
        if res.skipped is None:
            res.skipped = check_calibration(self.cam, rgb.shape)
        if res.skipped is not None:
            return res
        cam = self.cam
        assert cam is not None
        if self._marker is not None:
            # The gripper barely moves in the camera: look for its marker every few frames
            # and keep masking with the filtered pose in between.
            if self._frame % self.params.marker_every == 0:
                obs = self._marker.detect(rgb, cam)
                self._filter.update(None if obs is None else obs.T_cam_marker)
            res.T_cam_gripper = self._filter.pose
            if res.T_cam_gripper is not None:
                res.ignore = gripper_mask(res.T_cam_gripper, cam, self.params.marker)
        seg = segment_patches(rgb, self.params.patches, res.ignore)
        res.segmentation = seg
        res.detections, res.rejected = detect_bricks(
            rgb, seg.mask, seg.scale, cam, self.params.bricks, res.reasons, up_cam
        )
        if res.detections and depth is not None:
            if depth.shape[:2] != rgb.shape[:2] or depth.dtype.kind != "f":
                res.reasons["depth_unaligned"] += 1
            else:
                refine_with_depth(res.detections, depth, self.params, res.reasons)
        return res


def to_world(
    det: BrickDetection, T_world_cam: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A detection in the world frame: position (3,), covariance (3, 3), yaw, yaw variance."""
    T = T_world_cam @ det.T_cam_brick
    R = T_world_cam[:3, :3]
    yaw = float(np.arctan2(T[1, 0], T[0, 0]))
    return T[:3, 3].copy(), R @ det.cov_cam @ R.T, yaw, det.yaw_sigma**2
