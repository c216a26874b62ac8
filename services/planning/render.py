"""Pictures of a plan for a person to check: the wall in its colours with build-order
numbers, each stand with its reach, the drive between stands, and the orange segment."""

from __future__ import annotations

import cv2
import numpy as np

from services.vocab import BRICK_HEIGHT, BRICK_RGB, BrickType

from .plan import WallPlan

PX_PER_M = 260
_MARGIN = 40
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_STAND_BGR = [(40, 40, 40), (160, 60, 160), (0, 140, 200), (120, 120, 0), (0, 0, 170)]


def _bgr(kind: BrickType) -> tuple[int, int, int]:
    r, g, b = BRICK_RGB[kind]
    return (b, g, r)


def _text(img: np.ndarray, s: str, org: tuple[int, int], scale: float = 0.5, colour=(0, 0, 0)):
    cv2.putText(img, s, org, _FONT, scale, colour, 1, cv2.LINE_AA)


def _centred(img: np.ndarray, s: str, cx: int, cy: int, scale: float, colour) -> None:
    (w, h), _ = cv2.getTextSize(s, _FONT, scale, 2)
    cv2.putText(img, s, (cx - w // 2, cy + h // 2), _FONT, scale, colour, 2, cv2.LINE_AA)


def render_plan(plan: WallPlan) -> np.ndarray:
    """A BGR image of the colour segment (left) and the orange segment (right)."""
    wall, build = plan.wall, plan.build
    width_m = max(b.x_right for row in wall.bricks for b in row)
    xmax_m = max([width_m] + [s.x + plan.config.reach for s in build.stands])
    orange_w_m = 2 * 1.8 + plan.config.orange_gap
    n_stands = build.n_stands
    wall_h = int(wall.n_layers * BRICK_HEIGHT * PX_PER_M)
    band = 30 + 26 * n_stands
    w = int(_MARGIN * 3 + (xmax_m + orange_w_m) * PX_PER_M)
    h = _MARGIN * 2 + 40 + max(wall_h, int(5 * BRICK_HEIGHT * PX_PER_M)) + band
    img = np.full((h, w, 3), 255, np.uint8)
    top = _MARGIN + 40
    ground = top + wall_h

    def px(x_m: float, x0: int = _MARGIN) -> int:
        return int(round(x0 + x_m * PX_PER_M))

    title = (
        f"{build.method}: |S| = {n_stands}, d_S = {build.distance:.2f} m, "
        f"storage moves = {plan.storage.moves} (lower bound {plan.storage_bound})"
    )
    _text(img, title, (_MARGIN, _MARGIN), 0.6)
    stand_of: dict[tuple[int, int], int] = {}
    order_of: dict[tuple[int, int], int] = {}
    for j, s in enumerate(build.stands):
        for p in s.bricks:
            stand_of[(p.layer, p.index)] = j
            order_of[(p.layer, p.index)] = len(order_of) + 1
    layer_px = int(BRICK_HEIGHT * PX_PER_M)
    for row in wall.bricks:
        for b in row:
            y1 = ground - b.layer * layer_px
            p1, p2 = (px(b.x_left), y1 - layer_px), (px(b.x_right), y1)
            cv2.rectangle(img, p1, p2, _bgr(b.kind), -1)
            j = stand_of[(b.layer, b.index)]
            cv2.rectangle(img, p1, p2, _STAND_BGR[j % len(_STAND_BGR)], 2)
            cx, cy = px(b.centre), y1 - layer_px // 2
            _centred(img, str(order_of[(b.layer, b.index)]), cx, cy, 0.55, (255, 255, 255))
            _text(img, f"S{j + 1}", (cx - 9, y1 - 4), 0.32, (255, 255, 255))
    cv2.line(img, (px(-0.1), ground), (px(xmax_m), ground), (0, 0, 0), 2)
    prev = None
    for j, s in enumerate(build.stands):
        y = ground + 24 + 26 * j
        colour = _STAND_BGR[j % len(_STAND_BGR)]
        lo, hi = s.x - plan.config.reach, s.x + plan.config.reach
        cv2.line(img, (px(lo), y), (px(hi), y), colour, 2)
        cv2.line(img, (px(lo), y - 5), (px(lo), y + 5), colour, 2)
        cv2.line(img, (px(hi), y - 5), (px(hi), y + 5), colour, 2)
        cv2.drawMarker(img, (px(s.x), y), colour, cv2.MARKER_TRIANGLE_UP, 14, 2)
        _text(img, f"S{j + 1} x={s.x:.3f} m ({len(s.bricks)})", (px(hi) + 8, y + 5), 0.45, colour)
        if prev is not None:
            cv2.arrowedLine(img, prev, (px(s.x), y - 8), (90, 90, 90), 1, cv2.LINE_AA, 0, 0.08)
        prev = (px(s.x), y + 8)
    x0 = int(_MARGIN * 2 + xmax_m * PX_PER_M)
    _text(img, f"orange: d = {plan.orange.distance:.2f} m", (x0, top - 8), 0.5)
    order = 0
    for s in plan.orange.stands:
        left = s.x - 0.9
        for lay in s.layers:
            order += 1
            y1 = ground - lay * layer_px
            p1, p2 = (px(left, x0), y1 - layer_px), (px(left + 1.8, x0), y1)
            cv2.rectangle(img, p1, p2, _bgr(BrickType.ORANGE), -1)
            cv2.rectangle(img, p1, p2, (40, 40, 40), 1)
            _centred(img, str(order), px(s.x, x0), y1 - layer_px // 2, 0.55, (255, 255, 255))
        y = ground + 24
        cv2.drawMarker(img, (px(s.x, x0), y), (40, 40, 40), cv2.MARKER_TRIANGLE_UP, 14, 2)
        _text(img, f"O{s.stack + 1} x={s.x:.2f}", (px(s.x, x0) + 10, y + 5), 0.45)
    cv2.line(img, (x0, ground), (px(orange_w_m, x0), ground), (0, 0, 0), 2)
    return img


def write_png(img: np.ndarray, path: str) -> None:
    """Write a PNG; OpenCV reports failure by returning False, so turn that into OSError."""
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"{path}: could not encode PNG")
    with open(path, "wb") as f:
        f.write(buf.tobytes())
