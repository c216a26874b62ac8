"""The gripper's ArUco marker: its pose per camera, low-pass filtered, and a pixel mask.

The gripper hangs below the UAV in every camera's view and would pass for a brick, so
an ArUco marker on it is tracked in each camera and the pixels near the gripper are
discarded before patch segmentation (Lenz et al. 2020). The gripper moves little
relative to the cameras, so a low-pass filtered pose is steadier than each detection
and still masks the gripper when a frame misses the marker.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from services.uav_perception.camera import CameraModel


def _default_outline() -> np.ndarray:
    # The 0.5 x 0.4 m magnet plate with the marker at its centre, 0.1 m thick.
    x, y, z = 0.25, 0.2, 0.1
    return np.array([[sx * x, sy * y, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (0, -z)])


@dataclass(frozen=True)
class MarkerParams:
    dictionary: int = cv2.aruco.DICT_4X4_50
    marker_id: int = 0
    marker_length: float = 0.12  # m, black square edge
    outline: np.ndarray = field(default_factory=_default_outline)  # gripper corners, marker frame
    margin_px: int = 12  # grow the gripper's silhouette by this much (full resolution)
    alpha: float = 0.3  # low-pass weight of a new detection
    max_misses: int = 15  # frames a filtered pose survives without a detection
    downsample: int = 2  # detect on a smaller image: the marker is close and large


@dataclass
class MarkerObservation:
    T_cam_marker: np.ndarray  # 4x4
    corners: np.ndarray  # (4, 2) full-resolution px


class GripperMarkerDetector:
    """Finds the gripper marker in an RGB image and solves its pose (IPPE square)."""

    def __init__(self, params: MarkerParams = MarkerParams()) -> None:
        self.params = params
        dictionary = cv2.aruco.getPredefinedDictionary(params.dictionary)
        self._detector = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
        h = params.marker_length / 2
        # The corner order IPPE_SQUARE expects, which is also ArUco's.
        self._obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)

    def detect(self, rgb: np.ndarray, cam: CameraModel) -> MarkerObservation | None:
        d = self.params.downsample
        small = rgb if d <= 1 else cv2.resize(rgb, None, fx=1 / d, fy=1 / d)
        gray = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return None
        for c, i in zip(corners, ids.ravel(), strict=True):
            if int(i) != self.params.marker_id:
                continue
            px = (c.reshape(4, 2).astype(np.float64) + 0.5) * d - 0.5
            ok, rvec, tvec = cv2.solvePnP(
                self._obj, px, cam.matrix(), cam.dist_coeffs(), flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
            if not ok:
                return None
            T = np.eye(4)
            T[:3, :3] = cv2.Rodrigues(rvec)[0]
            T[:3, 3] = tvec.ravel()
            return MarkerObservation(T, px)
        return None


class GripperPoseFilter:
    """Exponential low-pass filter of one camera's T_cam_marker (position and rotation)."""

    def __init__(self, alpha: float = 0.3, max_misses: int = 15) -> None:
        self.alpha, self.max_misses = alpha, max_misses
        self.pose: np.ndarray | None = None
        self.misses = 0

    def update(self, T_cam_marker: np.ndarray | None) -> np.ndarray | None:
        if T_cam_marker is None:
            self.misses += 1
            if self.misses > self.max_misses:
                self.pose = None
            return self.pose
        self.misses = 0
        if self.pose is None:
            self.pose = T_cam_marker.copy()
            return self.pose
        a = self.alpha
        R = self.pose[:3, :3]
        # Step a fraction of the way along the rotation from the estimate to the detection.
        step = cv2.Rodrigues(R.T @ T_cam_marker[:3, :3])[0] * a
        self.pose[:3, :3] = R @ cv2.Rodrigues(step)[0]
        self.pose[:3, 3] = (1 - a) * self.pose[:3, 3] + a * T_cam_marker[:3, 3]
        return self.pose


def gripper_mask(
    T_cam_marker: np.ndarray, cam: CameraModel, params: MarkerParams = MarkerParams()
) -> np.ndarray:
    """uint8 mask (255 = gripper or near it) of the projected gripper outline."""
    mask = np.zeros((cam.height, cam.width), np.uint8)
    pts = (T_cam_marker[:3, :3] @ params.outline.T).T + T_cam_marker[:3, 3]
    pts = pts[pts[:, 2] > 0.02]  # only what is in front of the camera
    if len(pts) < 3:
        return mask
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.matrix(), cam.dist_coeffs())
    uv = np.clip(uv.reshape(-1, 2), -1e4, 1e4)
    hull = cv2.convexHull(uv.astype(np.float32)).astype(np.int32)
    cv2.fillConvexPoly(mask, hull, 255)
    if params.margin_px > 0:
        k = 2 * params.margin_px + 1
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return mask
