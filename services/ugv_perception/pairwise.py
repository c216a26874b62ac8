"""The pairwise terms of touching bricks (E^R, E^T) and the precision of the fit."""

from __future__ import annotations

import numpy as np

from services.ugv_perception.model import rot_z


def touching_pairs(poses: np.ndarray, sizes: np.ndarray, gap: float) -> np.ndarray:
    """(K,2) index pairs (i < j) of boxes whose surfaces come within `gap`.

    Bricks of the world model lie flat, so each box is a vertical prism: a rectangle in the
    ground plane times a height interval, and the distance of two of them is exactly
    sqrt(d_xy^2 + d_z^2), d_xy the distance of the rectangles (0 when they overlap)."""
    n = len(poses)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    c = poses[:, :2, 3]
    ax = poses[:, :2, 0] * (0.5 * sizes[:, 0:1])  # half-length along the brick's x
    ay = poses[:, :2, 1] * (0.5 * sizes[:, 1:2])
    quad = np.stack([c + ax + ay, c - ax + ay, c - ax - ay, c + ax - ay], 1)  # (n,4,2)
    zc = poses[:, 2, 3]
    zh = 0.5 * np.einsum("nk,nk->n", np.abs(poses[:, 2, :3]), sizes)
    lo, hi = quad.min(1), quad.max(1)
    i, j = np.triu_indices(n, 1)
    cand = np.all((lo[i] <= hi[j] + gap) & (lo[j] <= hi[i] + gap), axis=1)
    cand &= np.abs(zc[i] - zc[j]) <= zh[i] + zh[j] + gap
    i, j = i[cand], j[cand]
    if len(i) == 0:
        return np.zeros((0, 2), np.int64)
    dz = np.maximum(np.abs(zc[i] - zc[j]) - zh[i] - zh[j], 0.0)
    dxy = np.minimum(_quad_dist(quad[i], quad[j]), _quad_dist(quad[j], quad[i]))
    dxy[_overlap(quad[i], quad[j])] = 0.0
    keep = np.hypot(dxy, dz) <= gap
    return np.stack([i[keep], j[keep]], 1).astype(np.int64)


def _quad_dist(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(K,) smallest distance from the corners of rectangles A (K,4,2) to the edges of B."""
    a = B
    b = np.roll(B, -1, axis=1)
    e = b - a  # (K,4,2) edges
    v = A[:, :, None, :] - a[:, None, :, :]  # (K,4 corners,4 edges,2)
    t = np.clip(np.einsum("kcei,kei->kce", v, e) / np.einsum("kei,kei->ke", e, e)[:, None], 0, 1)
    d = v - t[..., None] * e[:, None]
    return np.sqrt(np.min(np.einsum("kcei,kcei->kce", d, d).reshape(len(A), -1), axis=1))


def _overlap(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(K,) whether rectangles A and B (K,4,2) intersect (separating axis test)."""
    sep = np.zeros(len(A), bool)
    for Q in (A, B):
        for k in (0, 1):
            ax = Q[:, k + 1] - Q[:, k]
            ax = np.stack([-ax[:, 1], ax[:, 0]], 1)
            pa = np.einsum("kci,ki->kc", A, ax)
            pb = np.einsum("kci,ki->kc", B, ax)
            sep |= (pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1))
    return ~sep


def pairwise_terms(
    H: np.ndarray,
    g: np.ndarray,
    x: np.ndarray,
    c: np.ndarray,
    pairs: np.ndarray,
    lam_r: float,
    lam_t: float,
) -> float:
    """Add E^R and E^T of every touching pair to the normal equations; return their cost.

    For bricks lying flat, E^R = lam_r ||R(th_i - th_j) - I||_F^2 = 4 lam_r (1 - cos(th_i - th_j))
    and E^T = lam_t ||R(-th_i)(d_ij + t_j - t_i) - d_ij||^2 with d_ij = c_j - c_i."""
    if len(pairs) == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    phi = x[i, 0] - x[j, 0]
    sr = np.sqrt(lam_r) * np.sqrt(8.0)
    rr = sr * np.sin(phi / 2)
    jr = sr * 0.5 * np.cos(phi / 2)
    gi, gj = 4 * i, 4 * j
    np.add.at(H, (gi, gi), jr * jr)
    np.add.at(H, (gj, gj), jr * jr)
    np.add.at(H, (gi, gj), -jr * jr)
    np.add.at(H, (gj, gi), -jr * jr)
    np.add.at(g, gi, jr * rr)
    np.add.at(g, gj, -jr * rr)

    d = c[j] - c[i]
    v = d + x[j, 1:] - x[i, 1:]
    Rt = rot_z(-x[i, 0])  # (K,3,3)
    u = np.einsum("kab,kb->ka", Rt, v)
    st = np.sqrt(lam_t)
    rt = st * (u - d)  # (K,3)
    # Jacobian blocks (K,3,4) w.r.t. brick i and brick j parameters
    Ji = np.zeros((len(i), 3, 4))
    Jj = np.zeros((len(i), 3, 4))
    Ji[:, :, 0] = st * np.stack([u[:, 1], -u[:, 0], np.zeros(len(i))], 1)  # -z x u
    Ji[:, :, 1:] = -st * Rt
    Jj[:, :, 1:] = st * Rt
    for (A, ga), (B, gb_) in [((Ji, gi), (Ji, gi)), ((Ji, gi), (Jj, gj)),
                              ((Jj, gj), (Ji, gi)), ((Jj, gj), (Jj, gj))]:  # fmt: skip
        blk = np.einsum("kra,krb->kab", A, B)
        rows = ga[:, None, None] + np.arange(4)[None, :, None]
        cols = gb_[:, None, None] + np.arange(4)[None, None, :]
        np.add.at(H, (np.broadcast_to(rows, blk.shape), np.broadcast_to(cols, blk.shape)), blk)
    np.add.at(g, (gi[:, None] + np.arange(4)[None]), np.einsum("kra,kr->ka", Ji, rt))
    np.add.at(g, (gj[:, None] + np.arange(4)[None]), np.einsum("kra,kr->ka", Jj, rt))
    return float(np.sum(rr * rr) + np.sum(rt * rt))


def precision(
    H: np.ndarray, frozen: np.ndarray, matches: np.ndarray, sq_res: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma yaw and horizontal translation per brick from the last normal equations.

    The data rows carry weight 1/M(j), so cov = D H^-1 D with D = s_j / sqrt(M_j) per brick
    block, s_j^2 the brick's residual variance. Pairwise terms stay in H: a wall brick that is
    only pinned by its neighbours is as precise as the wall."""
    m = np.maximum(matches, 1)
    s2 = sq_res / np.maximum(m - 4, 1)
    d = np.repeat(np.sqrt(s2 / m), 4)
    free = np.flatnonzero(~frozen)
    Cf = np.full((4 * n, 4 * n), 0.0)
    Cf[np.diag_indices_from(Cf)] = np.inf
    try:
        Cf[np.ix_(free, free)] = np.linalg.inv(H[np.ix_(free, free)] + 1e-9 * np.eye(len(free)))
    except np.linalg.LinAlgError:
        return np.full(n, np.inf), np.full(n, np.inf)
    with np.errstate(invalid="ignore"):
        C = Cf * d[:, None] * d[None, :]
    blk = C.reshape(n, 4, n, 4)[np.arange(n), :, np.arange(n), :]  # (n,4,4) diagonal blocks
    sig_yaw = np.sqrt(np.maximum(blk[:, 0, 0], 0))
    sig_xy = np.sqrt(np.maximum(np.linalg.eigvalsh(blk[:, 1:3, 1:3])[:, -1], 0))
    bad = (matches < 5) | frozen.reshape(n, 4)[:, 0] | ~np.isfinite(sig_yaw + sig_xy)
    sig_yaw[bad], sig_xy[bad] = np.inf, np.inf
    return sig_yaw, sig_xy
