"""Correspondences for the per-brick optimisation: which scan point belongs to which brick,
the rows of both directions (model -> scan and scan -> box), and the edge bookkeeping."""

from __future__ import annotations

import numpy as np

PLANE, EDGE_PLANE, EDGE_POINT, SKIP = 0, 1, 2, 3  # kinds of correspondence rows


def nearest_box(
    q: np.ndarray, poses: np.ndarray, sizes: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per point: index of the nearest box surface within `reach` (-1: none) and its distance.

    One box at a time over the points inside its grown bounding box: the (points x boxes)
    table would be 20x bigger than what is near any one brick."""
    best = np.full(len(q), np.inf)
    owner = np.full(len(q), -1, np.int64)
    half = 0.5 * sizes
    for b in range(len(poses)):
        r = np.abs(poses[b, :3, :3]) @ half[b] + reach  # half extent of the rotated box + reach
        lo, hi = poses[b, :3, 3] - r, poses[b, :3, 3] + r
        idx = np.flatnonzero(np.all((q >= lo) & (q <= hi), axis=1))
        loc = (q[idx] - poses[b, :3, 3]) @ poses[b, :3, :3]
        ex = np.abs(loc) - half[b]
        m = ex.max(axis=1)
        d = np.where(m > 0, np.linalg.norm(np.maximum(ex, 0.0), axis=1), -m)
        better = (d < best[idx]) & (d < reach)
        best[idx[better]] = d[better]
        owner[idx[better]] = b
    return owner, best


def yaw_apply(yaw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate each row of v about z by its own yaw (cheaper than stacking 3x3 matrices)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], 1)


def scan_to_box(
    q: np.ndarray,
    qn: np.ndarray,
    owner: np.ndarray,
    R: np.ndarray,
    centre: np.ndarray,
    sizes: np.ndarray,
    dmax: float,
    edge_offset: float,
    edge_band: float,
    lambda_dot: float,
) -> tuple[np.ndarray, ...]:
    """Scan -> model rows against the exact box of each scan point's brick (no search).

    The model point is the closest point on the box surface. Inside a face it is a plane row;
    a point past a face's border (the model does not cover it) is a row along the distance
    gradient, which pulls the box over it; points right at a border are left out."""
    h = 0.5 * sizes[owner]
    Rj = R[owner]
    loc = np.einsum("kji,kj->ki", Rj, q - centre[owner])
    ex = np.abs(loc) - h
    ar = np.arange(len(q))
    f = np.argmax(ex, axis=1)
    ext = ex.copy()
    ext[ar, f] = -np.inf
    tang = ext.max(axis=1)  # > 0: past the border of the nearest face
    cl = np.clip(loc, -h, h)
    cl[ar, f] = np.sign(loc[ar, f]) * h[ar, f]
    off = loc - cl
    dist = np.linalg.norm(off, axis=1)
    n_loc = np.zeros_like(loc)
    n_loc[ar, f] = np.where(loc[ar, f] >= 0, 1.0, -1.0)
    out = tang > 0
    n_loc[out] = off[out] / np.maximum(dist[out, None], 1e-12)
    n_w = np.einsum("kij,kj->ki", Rj, n_loc)
    p_w = np.einsum("kij,kj->ki", Rj, cl) + centre[owner]
    r = np.einsum("ij,ij->i", p_w - q, n_w)
    kind = np.where(tang > edge_offset, EDGE_PLANE, np.where(tang < -edge_band, PLANE, SKIP))
    ok = (np.abs(r) < dmax) & (n_loc[:, 2] > -0.5)  # nobody sees a brick's bottom
    ok &= (kind != PLANE) | (np.einsum("ij,ij->i", n_w, qn) > lambda_dot)
    kind = np.where(ok, kind, SKIP)
    return p_w, n_w, p_w - centre[owner], kind, q, owner


def cap_per_label(lab: np.ndarray, cap: int, rng: np.random.Generator) -> np.ndarray:
    """Sorted indices keeping at most `cap` random members of every label (cost per brick
    stays bounded; 2 cm voxels on a near 1.8 m brick give thousands of points)."""
    order = rng.permutation(len(lab))
    srt = order[np.argsort(lab[order], kind="stable")]
    ls = lab[srt]
    start = np.searchsorted(ls, ls, side="left")
    rank = np.arange(len(ls)) - start
    return np.sort(srt[rank < cap])


def near_edge(
    pts: np.ndarray, lab: np.ndarray, poses: np.ndarray, sizes: np.ndarray, band: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Model points within `band` of the border of the box face they lie on, and per brick
    whether its position along its long axis is pinned without bias: an end face in view, or
    both ends of the top face. One top end alone is not: range noise smears the scan's edge
    outwards, and with nothing on the other end to balance it the brick slides by ~sigma."""
    loc = np.einsum("kji,kj->ki", poses[lab, :3, :3], pts - poses[lab, :3, 3])
    half = 0.5 * sizes[lab]
    gap = half - np.abs(loc)  # per axis; ~0 on the face's own axis
    face = np.argmin(np.abs(gap), axis=1)
    g2 = gap.copy()
    g2[np.arange(len(pts)), face] = np.inf
    edge = g2.min(axis=1) < band
    end_face = np.bincount(lab[(face == 0) & ~edge], minlength=n) >= 10
    top = face == 2
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    np.minimum.at(lo, lab[top], loc[top, 0] + half[top, 0])
    np.maximum.at(hi, lab[top], loc[top, 0] - half[top, 0])
    both_ends = (lo < band) & (hi > -band)
    return edge, end_face | both_ends
