"""Side view of a descent through the cone: a picture a person can check (OpenCV, PNG)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from .cone import ConeOfDescent


def draw_descent(
    track: Sequence[tuple[float, float, bool]],
    target_altitude: float,
    cone: ConeOfDescent,
    size: tuple[int, int] = (640, 480),
) -> np.ndarray:
    """`track` is (horizontal offset m, altitude m, descending?) per step; returns a BGR image.

    Green: descending inside the cone; red: holding height outside it. The outer cone
    (half-angle) is solid, the inner one (half-angle - hysteresis) dashed.
    """
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    top = max(max((a for _, a, _ in track), default=1.0), target_altitude + 0.5) + 0.2
    span_x = (
        max(max((abs(o) for o, _, _ in track), default=0.2), cone.radius(top - target_altitude))
        * 1.2
    )

    def px(off: float, alt: float) -> tuple[int, int]:
        return int(w / 2 + off / span_x * (w / 2 - 20)), int(h - 20 - (alt / top) * (h - 40))

    cv2.line(img, px(-span_x, 0.0), px(span_x, 0.0), (120, 120, 120), 1)
    cv2.line(img, px(-span_x, target_altitude), px(span_x, target_altitude), (200, 200, 200), 1)
    for inner, color in ((False, (60, 60, 60)), (True, (160, 160, 160))):
        heights = np.linspace(0.0, top - target_altitude, 40)
        for sign in (-1, 1):
            pts = [px(sign * cone.radius(z, inner), target_altitude + z) for z in heights]
            for k, (a, b) in enumerate(zip(pts, pts[1:], strict=False)):
                if not inner or k % 2 == 0:
                    cv2.line(img, a, b, color, 1, cv2.LINE_AA)
    for (o1, a1, d1), (o2, a2, _) in zip(track, track[1:], strict=False):
        cv2.line(
            img, px(o1, a1), px(o2, a2), (40, 160, 40) if d1 else (40, 40, 220), 2, cv2.LINE_AA
        )
    cv2.putText(
        img,
        f"cone {cone.half_angle_deg:g} deg (+-{cone.hysteresis_deg:g}), "
        f"r={cone.radius_at_target * 100:g} cm at target",
        (10, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return img
