"""Patch candidates: contours of the patch mask that simplify to four corners, refined.

Contours with exactly four corners after simplification are the paper's candidates;
their corners are then refined to sub-pixel by fitting a line to each side.
"""

from __future__ import annotations

from collections import Counter
from typing import Protocol

import cv2
import numpy as np


class QuadParams(Protocol):
    min_area: float  # segmentation px^2
    max_area_frac: float
    border: int
    approx_eps: float
    min_fill: float


_PREV, _NEXT = [3, 0, 1, 2], [1, 2, 3, 0]
# The mask edge lies this far outside the outermost patch pixel centres (segmentation px).
EDGE_OFFSET = 0.35


def find_quads(mask: np.ndarray, params: QuadParams, reasons: Counter[str]) -> np.ndarray:
    """Contours of the mask that simplify to convex quadrilaterals: (M, 4, 2) float64
    corners in segmentation pixels, refined to sub-pixel."""
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    h, w = mask.shape
    max_area = params.max_area_frac * h * w
    b = params.border
    kept, approxes = [], []
    # Two-level hierarchy: a patch inside a brick inside a white (over-exposed) ground
    # region is still an outer boundary; hole boundaries (parent >= 0) are skipped.
    parents = hierarchy[0, :, 3] if hierarchy is not None else []
    for c, parent in zip(contours, parents, strict=True):
        if parent >= 0:
            continue
        area = cv2.contourArea(c)
        if area < params.min_area:
            continue  # specks are not candidates, not worth a reason each
        if area > max_area:
            reasons["too_large"] += 1
            continue
        x, y, bw, bh = cv2.boundingRect(c)
        if x < b or y < b or x + bw > w - b or y + bh > h - b:
            reasons["at_border"] += 1
            continue
        approx = cv2.approxPolyDP(c, params.approx_eps * cv2.arcLength(c, True), True)
        if len(approx) != 4 or not cv2.isContourConvex(approx):
            reasons["not_four_corners"] += 1
            continue
        if area < params.min_fill * cv2.contourArea(approx):
            reasons["not_four_corners"] += 1
            continue
        kept.append(c.reshape(-1, 2))
        approxes.append(approx.reshape(4, 2))
    return refine_quads(kept, approxes)


def refine_quads(contours: list[np.ndarray], approxes: list[np.ndarray]) -> np.ndarray:
    """Sub-pixel corners: fit a line to each side's contour run and intersect the lines.

    Contour points are the outermost patch pixel centres, inside the true edge, so each
    line is moved out by EDGE_OFFSET before intersecting. The approximation's vertices
    are contour points, so each side is a run of the contour between two of them. All
    sides of all quads are fitted at once (total least squares by sums), since per-side
    Python costs more than the arithmetic.
    """
    m = len(contours)
    if m == 0:
        return np.zeros((0, 4, 2))
    quads = np.stack(approxes).astype(np.float64)
    cid = np.repeat(np.arange(m), [len(c) for c in contours])
    allp = np.concatenate(contours).astype(np.float64)
    a = quads[cid]  # (N, 4, 2): each point's quad
    ab = a[:, _NEXT] - a
    length2 = np.maximum(np.sum(ab * ab, axis=2), 1e-12)
    rel = allp[:, None, :] - a
    t = np.sum(rel * ab, axis=2) / length2
    dist = np.abs(ab[..., 0] * rel[..., 1] - ab[..., 1] * rel[..., 0]) / np.sqrt(length2)
    near = (t > 0.15) & (t < 0.85) & (dist < np.maximum(1.5, 0.1 * np.sqrt(length2)))
    pi, si = np.nonzero(near)
    # Each side's two vertices join its points, so a side with no inner points is the
    # chord between its corners.
    vert = quads[:, [0, 1, 1, 2, 2, 3, 3, 0]].reshape(-1, 2)
    vert_sid = np.repeat(np.arange(4 * m), 2)
    pts = np.concatenate([allp[pi], vert])
    sid = np.concatenate([cid[pi] * 4 + si, vert_sid])
    cnt = np.bincount(sid, minlength=4 * m).astype(np.float64)
    mx = np.bincount(sid, pts[:, 0], 4 * m) / cnt
    my = np.bincount(sid, pts[:, 1], 4 * m) / cnt
    dx, dy = pts[:, 0] - mx[sid], pts[:, 1] - my[sid]
    sxx = np.bincount(sid, dx * dx, 4 * m)
    syy = np.bincount(sid, dy * dy, 4 * m)
    sxy = np.bincount(sid, dx * dy, 4 * m)
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # principal direction of each side
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1).reshape(m, 4, 2)
    p0 = np.stack([mx, my], axis=1).reshape(m, 4, 2)
    normal = np.stack([-u[..., 1], u[..., 0]], axis=2)
    away = np.sum(normal * (p0 - quads.mean(axis=1, keepdims=True)), axis=2, keepdims=True)
    p0 = p0 + EDGE_OFFSET * np.where(away < 0, -normal, normal)
    # Corner i is where side i-1 meets side i: p + s u = q + r w.
    p, pu = p0[:, _PREV], u[:, _PREV]
    q, qw = p0, u
    det = -pu[..., 0] * qw[..., 1] + pu[..., 1] * qw[..., 0]
    ok = np.abs(det) > 1e-6
    sdet = np.where(ok, det, 1.0)
    s = (-(q[..., 0] - p[..., 0]) * qw[..., 1] + (q[..., 1] - p[..., 1]) * qw[..., 0]) / sdet
    out = p + s[..., None] * pu
    # A wild intersection (a side too short to fit): keep that quad's polygon corners.
    bad = ~ok.all(axis=1) | (np.abs(out - quads).max(axis=(1, 2)) > 3.0)
    out[bad] = quads[bad]
    return out
