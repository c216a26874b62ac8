"""A calibrated pinhole camera: intrinsics, distortion and where it sits on the UAV.

The perception cores never guess a calibration: a camera whose model is missing or
malformed is reported by `check_calibration` and its frames are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics for an image of `width` x `height` pixels (OpenCV camera frame)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()
    # Mount on the UAV body (FLU); identity means "camera frame = body frame".
    T_body_cam: np.ndarray = field(default_factory=lambda: np.eye(4))

    def matrix(self) -> np.ndarray:
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.dist, dtype=np.float64).reshape(-1, 1)

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same lens seen at another resolution (e.g. a half-resolution pyramid level)."""
        sx, sy = width / self.width, height / self.height
        return CameraModel(
            width,
            height,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            self.dist,
            self.T_body_cam,
        )

    @classmethod
    def from_matrix(cls, K: np.ndarray, width: int, height: int, **kw: object) -> CameraModel:
        K = np.asarray(K, dtype=np.float64)
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], **kw)  # type: ignore[arg-type]


def check_calibration(cam: CameraModel | None, image_shape: tuple[int, ...]) -> str | None:
    """None if `cam` can interpret an image of `image_shape`, else a short reason."""
    if cam is None:
        return "no_calibration"
    vals = np.array([cam.fx, cam.fy, cam.cx, cam.cy], dtype=np.float64)
    if not np.all(np.isfinite(vals)) or cam.fx <= 0 or cam.fy <= 0:
        return "bad_calibration"
    if len(cam.dist) not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(cam.dist)):
        return "bad_calibration"
    T = np.asarray(cam.T_body_cam)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return "bad_calibration"
    h, w = image_shape[:2]
    if (w, h) != (cam.width, cam.height):
        return "calibration_size_mismatch"
    return None
