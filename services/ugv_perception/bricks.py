"""Individual brick pose optimisation: yaw and translation of every brick at once.

E_multi = sum_j 1/M(j) sum_i w_i ((R(th_j)(p_ji - c_j) + c_j + t_j - q_ji)^T n_ji)^2, with the
model normal n rotated along (exact, where the scan's normals carry the sensor noise), plus
pairwise terms that keep touching bricks' relative yaw (E^R) and translation (E^T) as they were
initialised, a ground term for bricks resting on the ground and, for a wall, a prior on each
brick's position along its row from the marker (the scan sees no end of a brick in a row).
One Gauss-Newton / LM step solves for the 4 parameters of every active brick together (a
small dense system: 4 x 20 unknowns); correspondences are re-found every iteration and kept
only when close (lambda_dist, shrinking) and when the normals agree (lambda_dot).

The scan side: every scan point near an active brick belongs to the box it lies nearest to.
While the correspondence distance shrinks, the rows use a capped sample of those points; once
it has shrunk (the bricks are within a few mm / tenths of a degree) the points are averaged
over 2.5 cm cells of the face they lie on, each cell a row weighted by the measurements it
holds (w_i; M(j) counts measurements). 3 cm range noise is larger than the 2 cm voxels, so a
voxel keeps most of its points' noise; a face cell averages it along the face normal, and all
measurements take part at the cost of a few hundred rows per brick.

Everything per iteration is vectorised over all bricks' rows at once: one nearest-neighbour
query of all model points into an index built once per point set, one closest-point-on-box
evaluation for all scan rows, and per-brick sums of the normal equations' entries with
`np.bincount`. A brick whose update falls below `brick_tol` has converged and drops out of
the remaining iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.ugv_perception.align import LAMBDA_C, LAMBDA_T
from services.ugv_perception.correspond import (
    PLANE,
    SKIP,
    cap_per_label,
    face_cells,
    near_edge,
    nearest_box,
    scan_to_box,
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
    edge_offset: float = 0.03  # m past a face's border that makes a scan point an edge row
    edge_band: float = 0.03  # m; model points this close to a face's border are edge points
    max_model_per_brick: int = 150
    max_scan_per_brick: int = 400  # face cells (each the mean of its scan points)
    cell: float = 0.025  # m, side of the face cells
    unpinned_sigma: float = 0.015  # m; floor of sigma_xy when only one end of a brick is seen
    symmetric: bool = True  # also match scan -> model
    noise_ref: float = 0.02  # m; residual scale before the first iteration has measured it
    # a brick whose update is below this (m, rad) has converged and is left where it is:
    # 10 um / 0.6 mdeg, a thousandth of what 3 cm range noise lets the scan pin down
    brick_tol: float = 1e-5


@dataclass(frozen=True)
class AxisPrior:
    """What the wall marker says about each brick's position along its own long axis.

    A wall's bricks touch end to end, so the scan sees no end of most of them: along its row
    a brick is only where the marker (the wall's origin and front line) and the blueprint put
    it. `ref` (N,3) are those positions, `axes` (N,3) the bricks' long axes, `sigma` the
    1-sigma of the marker's position (m)."""

    ref: np.ndarray
    axes: np.ndarray
    sigma: float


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


# the 10 distinct entries of a symmetric 4x4, row-major upper triangle
_IU = np.triu_indices(4)


def _sym_sums(lab: np.ndarray, J: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """(n,4,4) per-brick sums of w J^T J over rows labelled `lab` (J is (m,4))."""
    H = np.zeros((n, 4, 4))
    for a, b in zip(*_IU, strict=True):
        s = np.bincount(lab, weights=w * J[:, a] * J[:, b], minlength=n)
        H[:, a, b] = s
        H[:, b, a] = s
    return H


def _vec_sums(lab: np.ndarray, J: np.ndarray, wr: np.ndarray, n: int) -> np.ndarray:
    """(n,4) per-brick sums of (w r) J."""
    return np.stack([np.bincount(lab, weights=wr * J[:, a], minlength=n) for a in range(4)], 1)


def optimise_bricks(
    poses: np.ndarray,
    sizes: np.ndarray,
    model: ModelCloud,
    scan_points: np.ndarray,
    scan_normals: np.ndarray,
    index: NearestIndex | None = None,
    ground_z: float | None = None,
    active: np.ndarray | None = None,
    params: BrickParams | None = None,
    pairs: np.ndarray | None = None,
    axis_prior: AxisPrior | None = None,
    scan_weights: np.ndarray | None = None,
) -> BrickFit:
    """Refine every active brick's yaw and translation jointly (<= params.max_iter iterations).

    `scan_weights` are the measurements each scan point stands for (voxel counts; default 1).
    `index` is unused (kept for callers that have one): the optimisation builds its own over
    the face cells of the active bricks, which are much fewer than the scan points."""
    del index
    P = params or BrickParams()
    n = len(poses)
    act = np.ones(n, bool) if active is None else active.astype(bool)
    ids = np.flatnonzero(act)
    na = len(ids)
    counts = np.bincount(model.labels[model.labels >= 0], minlength=n)[:n]
    if na == 0:
        inf = np.full(n, np.inf)
        return BrickFit(poses.copy(), np.zeros(n), np.zeros((n, 3)), np.zeros(n, np.int64),
                        inf, inf.copy(), counts, 0)  # fmt: skip
    local = np.full(n, -1, np.int64)
    local[ids] = np.arange(na)
    Pa, Sa = poses[ids], sizes[ids]
    c = Pa[:, :3, 3].copy()

    # --- model points of the active bricks, a capped number each ---
    rng = np.random.default_rng(0)
    ml = model.labels
    sel = np.flatnonzero(ml >= 0)
    sel = sel[act[ml[sel]]]
    lab = local[ml[sel]]
    keep = cap_per_label(lab, P.max_model_per_brick, rng)
    sel, lab = sel[keep], lab[keep]
    mp, mn = model.points[sel], model.normals[sel]
    edge_pt, pinned = near_edge(mp, lab, Pa, Sa, P.edge_band, na)
    lever0 = mp - c[lab]

    # --- scan points the bricks can reach; each belongs to the box it lies nearest to, and
    # is averaged with its neighbours on the same face (see `face_cells`) ---
    reach = P.dist_start  # no correspondence is ever farther than this
    if len(mp):
        lo, hi = mp.min(0) - reach, mp.max(0) + reach
        cand = np.flatnonzero(np.all((scan_points >= lo) & (scan_points <= hi), axis=1))
        k, _ = nearest_box(scan_points[cand], Pa, Sa, reach)
        near = cand[k >= 0]  # bricks move a few cm: the nearest box now stays the owner
        own = k[k >= 0]
        sw = np.ones(len(near)) if scan_weights is None else scan_weights[near]
        sp_, sn_ = scan_points[near], scan_normals[near]
    else:
        own, sw, sp_, sn_ = np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))

    def cells(poses_now: np.ndarray) -> tuple:
        """Face cells at the bricks' current poses, a capped number per brick, indexed."""
        q, qn, sown, qw = face_cells(sp_, sn_, sw, own, poses_now, Sa, P.cell)
        keep = cap_per_label(sown, P.max_scan_per_brick, np.random.default_rng(1))
        q, qn, sown, qw = q[keep], qn[keep], sown[keep], qw[keep]
        return q, qn, sown, qw, (NearestIndex(q) if len(q) else None)

    # Until the bricks are close, the rows are a capped sample of the scan points themselves
    # (laid out on faces still 10 deg off, cells would mix faces near the corners).
    keep = cap_per_label(own, P.max_scan_per_brick // 2, rng)
    q, qn, sown, qw = sp_[keep], sn_[keep], own[keep], sw[keep]
    nn = NearestIndex(q) if len(q) else None
    recelled = False

    # --- fixed terms: touching pairs, ground contact, the marker line prior ---
    if pairs is None:
        pr = touching_pairs(Pa, Sa, P.touch_gap)
    else:
        pr = pairs[act[pairs[:, 0]] & act[pairs[:, 1]]] if len(pairs) else pairs
        pr = local[pr].reshape(-1, 2)
    corners = box_corners(Pa, Sa)
    on_ground = (
        np.zeros(na, bool) if ground_z is None else corners[:, :, 2].min(1) - ground_z < 0.03
    )
    half_h = c[:, 2] - corners[:, :, 2].min(1)
    if axis_prior is not None:
        lv = np.asarray(axis_prior.axes, float)[ids, :2]
        lv = lv / np.maximum(np.linalg.norm(lv, axis=1, keepdims=True), 1e-12)
        d0 = c[:, :2] - np.asarray(axis_prior.ref, float)[ids, :2]
        l_off = np.sum(d0 * lv, 1)  # offset along the axis from where the marker puts it
        l_sig2 = max(float(axis_prior.sigma), 1e-4) ** 2

    x = np.zeros((na, 4))  # per brick: yaw, tx, ty, tz
    s2 = np.full(na, P.noise_ref**2)  # residual variance per brick (plane rows)
    # Per brick, what its rows said when they were last evaluated. A brick whose update fell
    # below brick_tol has converged: its rows are not evaluated again and it stays where it
    # is, while the others go on (the per-iteration cost shrinks as bricks converge).
    Hb, gb = np.zeros((na, 4, 4)), np.zeros((na, 4))
    cb = np.zeros(na)
    matches, cnt, sq, mw = (
        np.zeros(na, np.int64),
        np.zeros(na, np.int64),
        np.zeros(na),
        np.zeros(na),
    )
    done = np.zeros(na, bool)
    prev = np.inf
    it = 0
    last = None
    for it in range(1, P.max_iter + 1):  # noqa: B007
        live = ~done
        mrow = np.flatnonzero(live[lab] & ~edge_pt)
        # Near a face's border, range noise along oblique rays moves points off the face on
        # one end and into the neighbouring face on the other: a yaw bias. Model points there
        # are left out; the border speaks through the scan -> box rows past it.
        ml_, l0 = lab[mrow], lever0[mrow]
        cy, sy = np.cos(x[:, 0]), np.sin(x[:, 0])
        cl, sl = cy[ml_], sy[ml_]
        lever = np.stack(
            [cl * l0[:, 0] - sl * l0[:, 1], sl * l0[:, 0] + cl * l0[:, 1], l0[:, 2]], 1
        )
        p = lever + c[ml_] + x[ml_, 1:]
        m0 = mn[mrow]
        nr = np.stack([cl * m0[:, 0] - sl * m0[:, 1], sl * m0[:, 0] + cl * m0[:, 1], m0[:, 2]], 1)
        dmax = max(P.dist_end, P.dist_start * P.dist_decay ** (it - 1))
        # correspondences both ways: model -> scan finds what the model claims, scan -> model
        # what the model fails to cover (a brick slid along its own face is only seen there)
        if nn is not None and len(p):
            si, d = nn.query(p)
            ok = (d < dmax) & (np.einsum("ij,ij->i", nr, qn[si]) > P.lambda_dot)
            ok &= sown[si] == ml_  # a scan point explains one brick only: the one it lies on
        else:
            si, ok = np.zeros(len(p), np.int64), np.zeros(len(p), bool)
        mk = np.flatnonzero(ok)
        kind = np.full(len(mk), PLANE)
        pk, nk, qk, lk, li = p[mk], nr[mk], q[si[mk]], lever[mk], ml_[mk]
        wk = qw[si[mk]]  # a row stands for as many measurements as its cell averages
        srow = np.flatnonzero(live[sown])
        if P.symmetric and len(srow):
            Rb = rot_z(x[:, 0]) @ Pa[:, :3, :3]
            sp, sn, sl_, sk, sq_, sj = scan_to_box(
                q[srow], qn[srow], sown[srow], Rb, c + x[:, 1:], Sa, dmax, P.edge_offset,
                P.edge_band, P.lambda_dot,
            )  # fmt: skip
            u = sk != SKIP
            pk, nk, qk = np.concatenate([pk, sp[u]]), np.concatenate([nk, sn[u]]), \
                np.concatenate([qk, sq_[u]])  # fmt: skip
            lk, li = np.concatenate([lk, sl_[u]]), np.concatenate([li, sj[u]])
            kind = np.concatenate([kind, sk[u]])
            wk = np.concatenate([wk, qw[srow][u]])
        matches = np.where(live, np.bincount(li, minlength=na), matches)
        mw = np.where(live, np.bincount(li, wk, minlength=na), mw)  # M(j) in measurements
        diff = pk - qk
        r = np.einsum("ij,ij->i", diff, nk)
        w = wk / np.maximum(mw[li], 1)
        w = w * np.where(np.abs(r) < 0.08, 1.0, 0.08 / np.maximum(np.abs(r), 1e-12))  # Huber
        # rows d r / d(yaw, t) = ((z x lever) . n, n); z x lever has no z component
        J = np.concatenate([(lk[:, 0] * nk[:, 1] - lk[:, 1] * nk[:, 0])[:, None], nk], 1)
        Hb[live] = _sym_sums(li, J, w, na)[live]
        gb[live] = _vec_sums(li, J, w * r, na)[live]
        cb[live] = np.bincount(li, w * r * r, minlength=na)[live]
        pk_ = kind == PLANE
        cnt[live] = np.bincount(li[pk_], minlength=na)[live]
        sq[live] = np.bincount(li[pk_], wk[pk_] * r[pk_] ** 2, minlength=na)[live]
        cost = float(cb.sum())

        H = np.zeros((4 * na, 4 * na))
        blk = np.arange(na)[:, None] * 4 + np.arange(4)[None]
        H[blk[:, :, None], blk[:, None, :]] = Hb
        g = gb.reshape(-1).copy()
        cost += pairwise_terms(H, g, x, c, pr, P.lambda_r, P.lambda_t)
        if ground_z is not None and on_ground.any():
            j = np.flatnonzero(on_ground)
            rg = np.sqrt(P.lambda_ground) * (c[j, 2] + x[j, 3] - half_h[j] - ground_z)
            H[4 * j + 3, 4 * j + 3] += P.lambda_ground
            g[4 * j + 3] += np.sqrt(P.lambda_ground) * rg
            cost += float(np.sum(rg * rg))
        if axis_prior is not None:
            # In units of the data rows (weights 1/M): a measurement of sigma_l weighs
            # s^2 / (M sigma_l^2), s the brick's residual scale, so that the covariance in
            # `precision` (D H^-1 D, D = s / sqrt(M)) gives sigma_l back where only it speaks.
            lam = s2 / np.maximum(mw, 1) / l_sig2
            rl = l_off + np.sum(x[:, 1:3] * lv, 1)
            ib = 4 * np.arange(na)
            for a in (0, 1):
                g[ib + 1 + a] += lam * rl * lv[:, a]
                for b in (0, 1):
                    H[ib + 1 + a, ib + 1 + b] += lam * lv[:, a] * lv[:, b]
            cost += float(np.sum(lam * rl * rl))
        frozen = np.repeat(matches < 3, 4)  # unseen bricks keep their pose
        free = np.flatnonzero(~frozen & np.repeat(live, 4))
        Hf = H[np.ix_(free, free)]
        # LM damping, and a weak prior at the guess: a direction the scan does not see (a
        # brick's long axis with neither end in view) stays put instead of drifting
        Hf[np.diag_indices_from(Hf)] += 1e-3 * np.diag(Hf) + P.lambda_prior
        g[free] += P.lambda_prior * x.reshape(-1)[free]
        delta = np.zeros(4 * na)
        if len(free):
            delta[free] = -_solve_spd(Hf, g[free])
        # measurement variance: a cell of k points has k r^2 ~ sigma^2
        s2 = np.where(cnt > 4, sq / np.maximum(cnt - 4, 1), s2)
        # `precision` scales by s^2 / M with M in measurements: hand it M and s^2 (M - 4)
        last = (H, frozen | np.repeat(cnt < 5, 4), mw.copy(), s2 * np.maximum(mw - 4, 1))
        x += delta.reshape(na, 4)
        done |= (np.abs(delta).reshape(na, 4).max(1) < P.brick_tol) & (dmax <= P.dist_end)
        if not recelled and dmax <= P.dist_end:
            # The bricks are close now: average the scan points over cells of the faces
            # where the bricks are (see `face_cells`), and go on with those.
            now = Pa.copy()
            now[:, :3, :3] = rot_z(x[:, 0]) @ Pa[:, :3, :3]
            now[:, :3, 3] = c + x[:, 1:]
            q, qn, sown, qw, nn = cells(now)
            recelled, done[:] = True, False
            prev = np.inf
            continue
        if done.all() or np.max(np.abs(delta)) < LAMBDA_T:
            break
        converged = np.isfinite(prev) and abs(prev - cost) <= LAMBDA_C * max(prev, 1e-12)
        if converged and dmax <= P.dist_end:
            break
        prev = cost

    sy_a, sxy_a = (
        precision(*last, na) if last is not None else (np.full(na, np.inf), np.full(na, np.inf))
    )
    if axis_prior is not None and axis_prior.sigma <= P.unpinned_sigma:
        pinned = np.ones(na, bool)  # the marker pins the position along the axis
    sxy_a = np.where(pinned, sxy_a, np.maximum(sxy_a, P.unpinned_sigma))
    out = poses.copy()
    out[ids, :3, :3] = rot_z(x[:, 0]) @ Pa[:, :3, :3]
    out[ids, :3, 3] = c + x[:, 1:]
    yaw, t = np.zeros(n), np.zeros((n, 3))
    yaw[ids], t[ids] = x[:, 0], x[:, 1:]
    m_all = np.zeros(n, np.int64)
    m_all[ids] = matches
    sig_yaw, sig_xy = np.full(n, np.inf), np.full(n, np.inf)
    sig_yaw[ids], sig_xy[ids] = sy_a, sxy_a
    return BrickFit(out, yaw, t, m_all, sig_yaw, sig_xy, counts, it)


def _solve_spd(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    from scipy.linalg import cho_factor, cho_solve

    try:
        return cho_solve(cho_factor(H), g)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(H, g, rcond=None)[0]
