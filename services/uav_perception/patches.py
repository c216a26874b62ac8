"""White-patch segmentation (Lenz et al. 2020, "Brick Detection & Pose Estimation").

The white ferromagnetic patches are bright and unsaturated next to strongly coloured
brick faces, so a pixel is *patch* when it is clearly less saturated and brighter than
its neighbourhood: ``S < S_mean - lambda_S  and  V > V_mean + lambda_V``, with the
local means from a large box filter, as chessboard detectors threshold locally.
Everything runs at half resolution: the patches are tens of pixels wide at 2-8 m and
the box filter costs the same for any kernel size.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

REFERENCE_WIDTH = 1280  # the paper's image width; kernel sizes below are given for it


@dataclass(frozen=True)
class PatchParams:
    box_kernel: int = 290  # px at REFERENCE_WIDTH, scaled with the image width
    downsample: int = 2
    lambda_s: int = 35
    lambda_v: int = 25
    min_value: int = 110  # a patch is never dark, whatever its neighbourhood
    # Over-exposure clips the sand to white and the local mean with it, so a clipped,
    # unsaturated pixel passes on its own; the corner checks still demand a coloured rim.
    v_clip: int = 250
    s_floor: int = 20


@dataclass
class PatchSegmentation:
    hsv: np.ndarray  # half-resolution HSV (OpenCV ranges: H 0-179, S and V 0-255)
    mask: np.ndarray  # uint8, 255 = patch, at the same resolution as hsv
    scale: float  # full-resolution pixels per segmentation pixel
    kernel: int  # box-filter size actually used, in segmentation pixels


def kernel_size(full_width: int, params: PatchParams) -> int:
    """Box-filter size in segmentation pixels: 290 px at 1280 wide, scaled, odd, >= 3."""
    k = round(params.box_kernel * full_width / REFERENCE_WIDTH / params.downsample)
    return max(3, k | 1)


def segment_patches(
    rgb: np.ndarray, params: PatchParams = PatchParams(), ignore: np.ndarray | None = None
) -> PatchSegmentation:
    """Segment candidate patch pixels of an RGB uint8 image.

    `ignore` is an optional full- or segmentation-resolution uint8 mask (non-zero =
    discard), e.g. the pixels around the gripper.
    """
    h, w = rgb.shape[:2]
    d = params.downsample
    small = cv2.resize(rgb, (w // d, h // d), interpolation=cv2.INTER_AREA) if d > 1 else rgb
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    s = np.ascontiguousarray(hsv[:, :, 1])
    v = np.ascontiguousarray(hsv[:, :, 2])
    k = kernel_size(w, params)
    s_mean = cv2.boxFilter(s, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    v_mean = cv2.boxFilter(v, -1, (k, k), borderType=cv2.BORDER_REFLECT)
    # Saturating uint8 arithmetic: S_mean - lambda_S below 0 means no pixel can pass.
    s_thr = cv2.max(cv2.subtract(s_mean, params.lambda_s), params.s_floor)
    v_thr = cv2.min(cv2.max(cv2.add(v_mean, params.lambda_v), params.min_value), params.v_clip)
    mask = cv2.bitwise_and(cv2.compare(s, s_thr, cv2.CMP_LT), cv2.compare(v, v_thr, cv2.CMP_GT))
    if ignore is not None:
        if ignore.shape[:2] != mask.shape:
            ignore = cv2.resize(ignore, mask.shape[::-1], interpolation=cv2.INTER_NEAREST)
        mask[ignore > 0] = 0
    return PatchSegmentation(hsv=hsv, mask=mask, scale=float(w) / small.shape[1], kernel=k)
