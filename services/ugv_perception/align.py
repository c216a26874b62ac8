"""Rough alignment: the whole model (pile or wall) against the preprocessed scan.

ICP over yaw and translation (the target's Z stays up): point-to-plane with a large
correspondence distance, then point-to-point with a small one. With a marker direction l the
cost gains E_dir = (1 - (R e_x)^T l)^2. Each stage stops when the update or the relative cost
change fall below the paper's thresholds (lambda_T = 5e-8, lambda_C = 1e-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.ugv_perception.model import rot_z, yaw_of
from services.ugv_perception.preprocess import Prepared

LAMBDA_T = 5e-8
LAMBDA_C = 1e-6


@dataclass(frozen=True)
class AlignResult:
    T_corr: np.ndarray  # 4x4 correction, applied on the left of the guessed target pose
    cost: float
    inlier_ratio: float  # model points with a correspondence in the last iteration
    iterations: int


def _increment(dtheta: float, dt: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """p -> R(dtheta) (p - centre) + centre + dt as a 4x4."""
    T = np.eye(4)
    R = rot_z(dtheta)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ centre + dt
    return T


def _huber(r: np.ndarray, k: float) -> np.ndarray:
    a = np.abs(r)
    return np.where(a <= k, 1.0, k / np.maximum(a, 1e-12))


def icp_stage(
    model_pts: np.ndarray,
    model_nrm: np.ndarray,
    prep: Prepared,
    T0: np.ndarray,
    max_dist: float,
    point_to_plane: bool,
    line_dir: np.ndarray | None = None,
    yaw0: float = 0.0,
    w_dir: float = 1.0,
    min_dot: float = 0.3,
    max_iter: int = 50,
) -> AlignResult:
    """One ICP stage from correction T0. `yaw0` is the guessed target yaw, which E_dir needs."""
    assert prep.index is not None
    T = T0.copy()
    prev_cost = np.inf
    ratio, it, cost = 0.0, 0, np.inf
    for it in range(1, max_iter + 1):  # noqa: B007
        p = model_pts @ T[:3, :3].T + T[:3, 3]
        n = model_nrm @ T[:3, :3].T
        idx, d = prep.index.query(p)
        ok = d < max_dist
        if prep.normals is not None and len(prep.normals):
            ok &= np.einsum("ij,ij->i", n, prep.normals[idx]) > min_dot
        m = int(ok.sum())
        ratio = m / max(len(p), 1)
        if m < 10:
            return AlignResult(T, np.inf, ratio, it)
        p, n, q = p[ok], n[ok], prep.scan.points[idx[ok]]
        c = p.mean(0)
        lever = p - c
        jth = np.stack([-lever[:, 1], lever[:, 0], np.zeros(m)], 1)  # z x (p - c)
        if point_to_plane:
            r = np.einsum("ij,ij->i", p - q, n)
            J = np.concatenate([np.einsum("ij,ij->i", jth, n)[:, None], n], 1)
            w = _huber(r, 0.05) / m
        else:
            r3 = p - q
            r = r3.reshape(-1)
            J = np.zeros((3 * m, 4))
            J[:, 0] = jth.reshape(-1)
            J[0::3, 1] = J[1::3, 2] = J[2::3, 3] = 1.0
            w = np.repeat(_huber(np.linalg.norm(r3, axis=1), 0.03), 3) / m
        H = J.T @ (J * w[:, None])
        g = J.T @ (w * r)
        cost = float(np.sum(w * r * r))
        if line_dir is not None:
            yaw = yaw0 + float(yaw_of(T))
            lyaw = float(np.arctan2(line_dir[1], line_dir[0]))
            rd = np.sqrt(w_dir) * (1.0 - np.cos(yaw - lyaw))
            jd = np.sqrt(w_dir) * np.sin(yaw - lyaw)
            H[0, 0] += jd * jd
            g[0] += jd * rd
            cost += rd * rd
        H += 1e-6 * np.eye(4)
        delta = -np.linalg.solve(H, g)
        T = _increment(delta[0], delta[1:], c) @ T
        if np.linalg.norm(delta) < LAMBDA_T:
            break
        if np.isfinite(prev_cost) and abs(prev_cost - cost) <= LAMBDA_C * max(prev_cost, 1e-12):
            break
        prev_cost = cost
    return AlignResult(T, cost, ratio, it)


def coarse_search(
    model_pts: np.ndarray,
    scan_pts: np.ndarray,
    max_yaw_deg: float = 14.0,
    yaw_step_deg: float = 1.0,
    max_shift: float = 0.6,
    cell: float = 0.05,
) -> tuple[np.ndarray, float]:
    """Global yaw/xy search by cross-correlating top-down occupancy images of model and scan.

    ICP alone falls into the neighbouring row of a regular pile (0.4 m pitch) when the guess is
    0.3 m off; the overlap of the whole footprint peaks only at the right offset. Returns the
    correction (4x4, about the model centre) and its overlap score (fraction of model cells)."""
    from scipy import ndimage

    c = model_pts.mean(0)
    pad = int(np.ceil(max_shift / cell)) + 2
    lo = np.minimum(model_pts[:, :2].min(0), scan_pts[:, :2].min(0)) - pad * cell
    hi = np.maximum(model_pts[:, :2].max(0), scan_pts[:, :2].max(0)) + pad * cell
    shape = tuple(np.ceil((hi - lo) / cell).astype(int) + 1)

    def raster(xy: np.ndarray) -> np.ndarray:
        ij = np.floor((xy - lo) / cell).astype(int)
        ok = np.all((ij >= 0) & (ij < shape), axis=1)
        img = np.zeros(shape)
        img[ij[ok, 0], ij[ok, 1]] = 1.0
        return img

    S = ndimage.grey_dilation(raster(scan_pts[:, :2]), size=3)
    FS = np.fft.rfft2(S)
    best = (-1.0, 0.0, np.zeros(2))
    k = pad - 2
    for dyaw in np.deg2rad(np.arange(-max_yaw_deg, max_yaw_deg + 1e-9, yaw_step_deg)):
        R = rot_z(dyaw)[:2, :2]
        M = raster((model_pts[:, :2] - c[:2]) @ R.T + c[:2])
        n = M.sum()
        if n == 0:
            continue
        cc = np.fft.irfft2(FS * np.conj(np.fft.rfft2(M)), s=shape)
        # shifts within +-k cells: indices wrap around
        win = np.concatenate([cc[: k + 1], cc[-k:]], 0)
        win = np.concatenate([win[:, : k + 1], win[:, -k:]], 1)
        i, j = np.unravel_index(int(np.argmax(win)), win.shape)
        score = win[i, j] / n
        if score > best[0]:
            di = i if i <= k else i - (2 * k + 1)
            dj = j if j <= k else j - (2 * k + 1)
            best = (float(score), float(dyaw), np.array([di, dj]) * cell)
    score, dyaw, t = best
    T = _increment(dyaw, np.array([t[0], t[1], 0.0]), c)
    return T, score


def rough_align(
    model_pts: np.ndarray,
    model_nrm: np.ndarray,
    prep: Prepared,
    T_init: np.ndarray | None = None,
    line_dir: np.ndarray | None = None,
    yaw0: float = 0.0,
    coarse_dist: float = 0.25,
    fine_dist: float = 0.08,
) -> AlignResult:
    """Point-to-plane with a large correspondence distance, then point-to-point with a small one."""
    T0 = np.eye(4) if T_init is None else T_init
    a = icp_stage(model_pts, model_nrm, prep, T0, coarse_dist, True, line_dir, yaw0)
    a = icp_stage(model_pts, model_nrm, prep, a.T_corr, 0.5 * coarse_dist, True, line_dir, yaw0)
    b = icp_stage(model_pts, model_nrm, prep, a.T_corr, fine_dist, False, line_dir, yaw0)
    return AlignResult(b.T_corr, b.cost, b.inlier_ratio, a.iterations + b.iterations)
