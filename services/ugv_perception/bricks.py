"""Individual brick pose optimisation: yaw and translation of every brick at once.

E_multi = sum_j 1/M(j) sum_i ((R(th_j)(p_ji - c_j) + c_j + t_j - q_ji)^T n_ji)^2, with the
model normal n rotated along (exact, where the scan's normals carry the sensor noise), plus
pairwise terms that keep touching bricks' relative yaw (E^R) and translation (E^T) as they were
initialised, and a ground term for bricks resting on the ground. One Gauss-Newton / LM step
solves for all 4N parameters together; correspondences are re-found every iteration and kept only
when close (lambda_dist, shrinking) and when the normals agree (lambda_dot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix

from services.ugv_perception.align import LAMBDA_C, LAMBDA_T
from services.ugv_perception.correspond import (
    EDGE_POINT,
    PLANE,
    SKIP,
    cap_per_label,
    near_edge,
    nearest_box,
    scan_to_box,
    yaw_apply,
)
from services.ugv_perception.model import rot_z
from services.ugv_perception.pairwise import pairwise_terms, precision, touching_pairs
from services.ugv_perception.preprocess import NearestIndex
from services.ugv_perception.render import ModelCloud, box_corners


@dataclass(frozen=True)
class BrickParams:
    lambda_r: float = 1e-3
    lambda_t: float = 0.02
    lambda_ground: float = 0.5
    lambda_dot: float = 0.5
    lambda_prior: float = 1e-4  # pull towards the guess, per parameter
    dist_start: float = 0.15  # m; bricks may be 5 cm / 10 deg from their guess
    dist_end: float = 0.05
    dist_decay: float = 0.8
    max_iter: int = 20
    touch_gap: float = 0.03  # m; bricks closer than this are "touching"
    point_weight: float = 1.0  # weight of the point-to-point rows of edge pairs
    edge_offset: float = 0.03  # m along the face that makes a pair an edge pair
    edge_band: float = 0.03  # m; model points this close to a face's border are edge points
    max_model_per_brick: int = 200
    max_scan_per_brick: int = 800
    interior_planes: bool = True
    unpinned_sigma: float = 0.015  # m; floor of sigma_xy when only one end of a brick is seen  # point-to-plane rows only away from the faces' borders
    symmetric: bool = True  # also match scan -> model


@dataclass(frozen=True)
class BrickFit:
    poses: np.ndarray  # (N,4,4) refined T_base_brick
    yaw: np.ndarray  # (N,) yaw corrections
    t: np.ndarray  # (N,3) translation corrections
    matches: np.ndarray  # (N,) correspondences in the last iteration
    sigma_yaw: np.ndarray  # (N,) rad, 1-sigma of the yaw the data pins down
    sigma_xy: np.ndarray  # (N,) m, 1-sigma along the worst horizontal direction
    model_points: np.ndarray  # (N,) model points per brick
    iterations: int


def optimise_bricks(
    poses: np.ndarray,
    sizes: np.ndarray,
    model: ModelCloud,
    scan_points: np.ndarray,
    scan_normals: np.ndarray,
    index: NearestIndex,
    ground_z: float | None = None,
    active: np.ndarray | None = None,
    params: BrickParams | None = None,
    pairs: np.ndarray | None = None,
) -> BrickFit:
    """Refine every active brick's yaw and translation jointly (<= params.max_iter iterations)."""
    P = params or BrickParams()
    n = len(poses)
    act = np.ones(n, bool) if active is None else active.astype(bool)
    sel = (model.labels >= 0) & act[np.clip(model.labels, 0, None)]
    mp, mn, lab = model.points[sel], model.normals[sel], model.labels[sel]
    rng = np.random.default_rng(0)
    keep = cap_per_label(lab, P.max_model_per_brick, rng)
    mp, mn, lab = mp[keep], mn[keep], lab[keep]
    near_edge_pt, pinned = near_edge(mp, lab, poses, sizes, P.edge_band, n)
    if len(mp):  # only scan points the active bricks can reach take part, a capped number each
        reach = P.dist_start + 0.1
        lo, hi = mp.min(0) - reach, mp.max(0) + reach
        box = np.all((scan_points >= lo) & (scan_points <= hi), axis=1)
        scan_points, scan_normals = scan_points[box], scan_normals[box]
        ids = np.flatnonzero(act)
        k, _ = nearest_box(scan_points, poses[ids], sizes[ids], reach)
        near = np.flatnonzero(k >= 0)
        sown = ids[k[near]]  # bricks move a few cm: the nearest box now stays the owner
        keep = cap_per_label(sown, P.max_scan_per_brick, rng)
        near, sown = near[keep], sown[keep]
        scan_points, scan_normals = scan_points[near], scan_normals[near]
        index = NearestIndex(scan_points)
    else:
        sown = np.zeros(0, np.int64)
    c = poses[:, :3, 3].copy()
    counts = np.bincount(lab, minlength=n)
    if pairs is None:
        pairs = touching_pairs(poses, sizes, P.touch_gap)
    pairs = pairs[act[pairs[:, 0]] & act[pairs[:, 1]]] if len(pairs) else pairs
    corners = box_corners(poses, sizes)
    on_ground = (
        np.zeros(n, bool) if ground_z is None else (corners[:, :, 2].min(1) - ground_z < 0.03) & act
    )
    half_h = c[:, 2] - corners[:, :, 2].min(1)

    x = np.zeros((n, 4))  # per brick: yaw, tx, ty, tz
    matches = np.zeros(n, np.int64)
    prev = np.inf
    it = 0
    last = None
    for it in range(1, P.max_iter + 1):  # noqa: B007
        R = rot_z(x[:, 0])  # (n,3,3)
        lever = yaw_apply(x[lab, 0], mp - c[lab])
        p = lever + c[lab] + x[lab, 1:]
        nr = yaw_apply(x[lab, 0], mn)
        dmax = max(P.dist_end, P.dist_start * P.dist_decay ** (it - 1))
        # correspondences both ways: model -> scan finds what the model claims, scan -> model
        # what the model fails to cover (a brick slid along its own face is only seen there)
        si, d = index.query(p)
        ok = (d < dmax) & (np.einsum("ij,ij->i", nr, scan_normals[si]) > P.lambda_dot)
        if len(sown):  # a scan point explains one brick only: the one whose box it lies on
            ok &= sown[si] == lab
        mk, ms = np.flatnonzero(ok), si[ok]
        edge = near_edge_pt[mk]
        plane_ok = ~near_edge_pt[mk] if P.interior_planes else np.ones(len(mk), bool)
        pk, nk, qk, lk, li = p[mk], nr[mk], scan_points[ms], lever[mk], lab[mk]
        kind = np.where(plane_ok, PLANE, np.where(edge, EDGE_POINT, SKIP))
        if P.symmetric and len(scan_points):
            sp, sn, sl, sk, sq, sj = scan_to_box(
                scan_points, scan_normals, sown, R @ poses[:, :3, :3], c + x[:, 1:], sizes,
                dmax, P.edge_offset, P.edge_band, P.lambda_dot,
            )  # fmt: skip
            pk, nk, qk = (
                np.concatenate([pk, sp]),
                np.concatenate([nk, sn]),
                np.concatenate([qk, sq]),
            )
            lk, li = np.concatenate([lk, sl]), np.concatenate([li, sj])
            kind = np.concatenate([kind, sk])
        use = kind != SKIP
        pk, nk, qk, lk, li, kind = pk[use], nk[use], qk[use], lk[use], li[use], kind[use]
        matches = np.bincount(li, minlength=n)
        diff = pk - qk
        plane_ok = kind != EDGE_POINT
        edge = kind == EDGE_POINT
        jrot = np.stack([-lk[:, 1], lk[:, 0], np.zeros(len(lk))], 1)  # z x lever
        r = np.einsum("ij,ij->i", diff, nk)
        w = 1.0 / np.maximum(matches[li], 1)
        w = w * np.where(np.abs(r) < 0.08, 1.0, 0.08 / np.maximum(np.abs(r), 1e-12))  # Huber
        J = np.concatenate([np.einsum("ij,ij->i", jrot, nk)[:, None], nk], 1)  # (m,4)
        # Near a face's border, range noise along oblique rays moves points off the face on
        # one end and into the neighbouring face on the other: a yaw bias. Plane rows there
        # are left out; the border only speaks through the edge rows below.
        w = w * (plane_ok | (P.point_weight == 0))
        wplane = w * plane_ok
        outer = J[:, :, None] * J[:, None, :] * wplane[:, None, None]
        gvec = J * (wplane * r)[:, None]
        cost = float(np.sum(wplane * r * r))
        if P.point_weight > 0:
            # Point-to-plane leaves a brick free to slide along its faces; pairs that are far
            # apart along the face (a model point past the real brick's end, a scan point past
            # the model's) carry that information, so they also pull point-to-point.
            # Only pairs at the brick's real edges: the end of the scan's coverage inside a
            # face is no edge and would pin the brick where the model was rendered.
            tang = np.linalg.norm(diff - r[:, None] * nk, axis=1)
            wp = P.point_weight * w * ((tang > P.edge_offset) & edge)
            sel = wp > 0  # rows [jrot | I]: J^T J = [[|jrot|^2, jrot^T], [jrot, I]]
            jr, wq, dq = jrot[sel], wp[sel], diff[sel]
            op = np.zeros((len(jr), 4, 4))
            op[:, 0, 0] = np.sum(jr * jr, 1)
            op[:, 0, 1:] = op[:, 1:, 0] = jr
            op[:, 1, 1] = op[:, 2, 2] = op[:, 3, 3] = 1.0
            outer[sel] += op * wq[:, None, None]
            gvec[sel] += np.concatenate([np.sum(jr * dq, 1)[:, None], dq], 1) * wq[:, None]
            cost += float(np.sum(wp * np.sum(diff * diff, 1)))
        # per-brick sums of the rows' J^T J and J^T r in one sparse product
        S = csr_matrix((np.ones(len(li)), (li, np.arange(len(li)))), shape=(n, len(li)))
        sums = S @ np.concatenate([outer.reshape(-1, 16), gvec], 1)
        Hb, gb = sums[:, :16], sums[:, 16:]

        H = np.zeros((4 * n, 4 * n))
        g = gb.reshape(-1).copy()
        blk = np.arange(n)[:, None] * 4 + np.arange(4)[None]
        H[blk[:, :, None], blk[:, None, :]] = Hb.reshape(n, 4, 4)
        cost += pairwise_terms(H, g, x, c, pairs, P.lambda_r, P.lambda_t)
        if ground_z is not None and on_ground.any():
            j = np.flatnonzero(on_ground)
            rg = np.sqrt(P.lambda_ground) * (c[j, 2] + x[j, 3] - half_h[j] - ground_z)
            H[4 * j + 3, 4 * j + 3] += P.lambda_ground
            g[4 * j + 3] += np.sqrt(P.lambda_ground) * rg
            cost += float(np.sum(rg * rg))
        frozen = np.repeat(~act | (matches < 3), 4)  # unseen bricks keep their pose
        free = np.flatnonzero(~frozen)
        Hf = H[np.ix_(free, free)]
        # LM damping, and a weak prior at the guess: a direction the scan does not see (a
        # brick's long axis with neither end in view) stays put instead of drifting
        Hf[np.diag_indices_from(Hf)] += 1e-3 * np.diag(Hf) + P.lambda_prior
        g[free] += P.lambda_prior * x.reshape(-1)[free]
        delta = np.zeros(4 * n)
        if len(free):
            delta[free] = -_solve_spd(Hf, g[free])
        pl = kind == PLANE
        last = (
            H,
            frozen,
            np.bincount(li[pl], minlength=n),
            np.bincount(li[pl], r[pl] ** 2, minlength=n),
        )
        x += delta.reshape(n, 4)
        if np.max(np.abs(delta)) < LAMBDA_T:
            break
        if abs(prev - cost) <= LAMBDA_C * max(prev, 1e-12) and dmax <= P.dist_end:
            break
        prev = cost

    sig_yaw, sig_xy = (
        precision(*last, n) if last is not None else (np.full(n, np.inf), np.full(n, np.inf))
    )
    sig_xy = np.where(pinned, sig_xy, np.maximum(sig_xy, P.unpinned_sigma))
    out = poses.copy()
    R = rot_z(x[:, 0])
    out[:, :3, :3] = R @ poses[:, :3, :3]
    out[:, :3, 3] = c + x[:, 1:]
    return BrickFit(out, x[:, 0].copy(), x[:, 1:].copy(), matches, sig_yaw, sig_xy, counts, it)


def _solve_spd(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    from scipy.linalg import cho_factor, cho_solve

    try:
        return cho_solve(cho_factor(H), g)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(H, g, rcond=None)[0]
