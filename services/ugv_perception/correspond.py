"""Correspondences for the per-brick optimisation: which scan point belongs to which brick,
the rows of both directions (model -> scan and scan -> box), and the edge bookkeeping."""

from __future__ import annotations

import numpy as np

PLANE, EDGE_PLANE, SKIP = 0, 1, 3  # kinds of correspondence rows


def nearest_box(
    q: np.ndarray, poses: np.ndarray, sizes: np.ndarray, reach: float, cell: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Per point: index of the nearest box surface within `reach` (-1: none) and its distance.

    One box at a time over the points inside its grown bounding box, found through a 2-D grid
    of `cell` columns (points sorted by column): the (points x boxes) table would be 20x
    bigger than what is near any one brick."""
    best = np.full(len(q), np.inf)
    owner = np.full(len(q), -1, np.int64)
    if len(q) == 0:
        return owner, best
    half = 0.5 * sizes
    o = q[:, :2].min(0)
    ij = np.floor((q[:, :2] - o) / cell).astype(np.int64)
    nx, ny = ij.max(0) + 1
    key = ij[:, 0] * ny + ij[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    for b in range(len(poses)):
        r = np.abs(poses[b, :3, :3]) @ half[b] + reach  # half extent of the rotated box + reach
        lo, hi = poses[b, :3, 3] - r, poses[b, :3, 3] + r
        (i0, j0), (i1, j1) = (
            np.clip(np.floor((v[:2] - o) / cell).astype(np.int64), 0, [nx - 1, ny - 1])
            for v in (lo, hi)
        )
        cols = np.arange(i0, i1 + 1) * ny
        st, en = np.searchsorted(ks, cols + j0), np.searchsorted(ks, cols + j1, side="right")
        if not np.any(en > st):
            continue
        idx = order[np.concatenate([np.arange(a, e) for a, e in zip(st, en, strict=True)])]
        qi = q[idx]
        inside = np.all((qi >= lo) & (qi <= hi), axis=1)
        idx, qi = idx[inside], qi[inside]
        ex = np.abs((qi - poses[b, :3, 3]) @ poses[b, :3, :3]) - half[b]
        m = ex.max(axis=1)
        d = -m
        out = m > 0
        if out.any():
            d[out] = np.sqrt(np.sum(np.maximum(ex[out], 0.0) ** 2, axis=1))
        better = (d < best[idx]) & (d < reach)
        best[idx[better]] = d[better]
        owner[idx[better]] = b
    return owner, best


def face_cells(
    q: np.ndarray,
    qn: np.ndarray,
    weight: np.ndarray,
    owner: np.ndarray,
    poses: np.ndarray,
    sizes: np.ndarray,
    cell: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Average the scan points of each brick over `cell` squares of the box face they lie
    nearest to: (means, mean normals, owners, summed weights). `weight` is what each point
    stands for (a voxel centroid: the measurements it averages).

    Range noise (3 cm) is larger than the 2 cm voxels, so a voxel centroid keeps most of a
    point's noise; a cell spans the face's two directions only and averages the noise of all
    its points along the third. For point-to-plane rows a cell's mean, weighted by its count,
    gives the same normal equations as its points. The grid starts at each face's border so
    that no cell straddles it."""
    if len(q) == 0:
        z = np.zeros((0, 3))
        return z, z.copy(), np.zeros(0, np.int64), np.zeros(0)
    h = 0.5 * sizes[owner]
    v = q - poses[owner, :3, 3]
    if np.all(np.abs(poses[:, 2, 2] - 1.0) < 1e-9):  # upright boxes: a 2-D rotation
        cs, sn = poses[owner, 0, 0], poses[owner, 1, 0]
        loc = np.stack([cs * v[:, 0] + sn * v[:, 1], cs * v[:, 1] - sn * v[:, 0], v[:, 2]], 1)
    else:
        loc = np.einsum("kji,kj->ki", poses[owner, :3, :3], v)
    f = np.argmax(np.abs(loc) - h, axis=1)
    ar = np.arange(len(q))
    side = 2 * f + (loc[ar, f] >= 0)
    K = 1 << 12
    u = np.clip(np.floor((loc + h) / cell).astype(np.int64) + 8, 0, K - 1)
    ta = np.where(f == 0, 1, 0)  # the face's two in-plane axes
    tb = np.where(f == 2, 1, 2)
    key = ((owner * 6 + side) * K + u[ar, ta]) * K + u[ar, tb]
    order = np.argsort(key)
    ks = key[order]
    new = np.concatenate([[True], ks[1:] != ks[:-1]])
    inv = np.empty(len(q), np.int64)
    inv[order] = np.cumsum(new) - 1
    first = order[new]
    cnt = np.bincount(inv, weight)
    mean = np.stack([np.bincount(inv, weight * q[:, a]) for a in range(3)], 1) / cnt[:, None]
    nrm = np.stack([np.bincount(inv, weight * qn[:, a]) for a in range(3)], 1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return mean, nrm, owner[first], cnt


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
    gradient, which pulls the box over it; points right at a border are left out.
    Written out per component: batched 3x3 products of tens of thousands of points are the
    per-iteration cost of the whole optimisation."""
    k = len(q)
    h = 0.5 * sizes[owner]
    v = q - centre[owner]
    upright = bool(np.all(np.abs(R[:, 2, 2] - 1.0) < 1e-9))
    if upright:  # boxes that only turn about z (the world model's bricks): 2-D rotations
        cs, sn = R[owner, 0, 0], R[owner, 1, 0]
        loc = np.stack([cs * v[:, 0] + sn * v[:, 1], cs * v[:, 1] - sn * v[:, 0], v[:, 2]], 1)
    else:
        Rj = R[owner].reshape(k, 9)  # row-major: R[a, b] = Rj[:, 3a + b]
        loc = np.empty((k, 3))
        for b in range(3):  # loc = R^T v
            loc[:, b] = Rj[:, b] * v[:, 0] + Rj[:, 3 + b] * v[:, 1] + Rj[:, 6 + b] * v[:, 2]
    ex = np.abs(loc) - h
    ar = np.arange(k)
    f = np.argmax(ex, axis=1)
    # the second largest of the three: > 0 means past the border of the nearest face
    tang = ex.sum(axis=1) - ex[ar, f] - ex.min(axis=1)
    sgn = np.where(loc[ar, f] >= 0, 1.0, -1.0)
    cl = np.clip(loc, -h, h)
    cl[ar, f] = sgn * h[ar, f]
    off = loc - cl
    out = tang > 0
    n_loc = np.zeros_like(loc)
    n_loc[ar, f] = sgn
    if out.any():
        dist = np.sqrt(np.sum(off[out] ** 2, axis=1))
        n_loc[out] = off[out] / np.maximum(dist[:, None], 1e-12)
    if upright:
        n_w = np.stack([cs * n_loc[:, 0] - sn * n_loc[:, 1], sn * n_loc[:, 0] + cs * n_loc[:, 1],
                        n_loc[:, 2]], 1)  # fmt: skip
        p_w = np.stack([cs * cl[:, 0] - sn * cl[:, 1], sn * cl[:, 0] + cs * cl[:, 1], cl[:, 2]], 1)
    else:
        n_w = np.empty((k, 3))
        p_w = np.empty((k, 3))
        for a in range(3):  # back to the world: R n, R cl + centre
            ra = Rj[:, 3 * a : 3 * a + 3]
            n_w[:, a] = ra[:, 0] * n_loc[:, 0] + ra[:, 1] * n_loc[:, 1] + ra[:, 2] * n_loc[:, 2]
            p_w[:, a] = ra[:, 0] * cl[:, 0] + ra[:, 1] * cl[:, 1] + ra[:, 2] * cl[:, 2]
    lever = p_w.copy()
    p_w += centre[owner]
    d = p_w - q
    r = d[:, 0] * n_w[:, 0] + d[:, 1] * n_w[:, 1] + d[:, 2] * n_w[:, 2]
    kind = np.where(tang > edge_offset, EDGE_PLANE, np.where(tang < -edge_band, PLANE, SKIP))
    ok = (np.abs(r) < dmax) & (n_loc[:, 2] > -0.5)  # nobody sees a brick's bottom
    dot = n_w[:, 0] * qn[:, 0] + n_w[:, 1] * qn[:, 1] + n_w[:, 2] * qn[:, 2]
    ok &= (kind != PLANE) | (dot > lambda_dot)
    kind = np.where(ok, kind, SKIP)
    return p_w, n_w, lever, kind, q, owner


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
