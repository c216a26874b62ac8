"""Batched IPPE: planar pose from four or more points for many planes at once, in numpy.

Infinitesimal Plane-based Pose Estimation (Collins & Bartoli 2014), as in OpenCV's
SOLVEPNP_IPPE: the rotation follows from the homography's Jacobian at the plane's
origin, which is far less noise-sensitive for a small, distant patch than decomposing
the homography; of its two solutions the caller picks. One OpenCV call per patch costs
~40 us here, so a frame with 40 patches spends less time in this than in one call each.
"""

from __future__ import annotations

import numpy as np


def homographies(obj_xy: np.ndarray, img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact homographies (M, 3, 3) with H[2, 2] = 1 from 4 plane points (4, 2) to each
    quad's normalised image points (M, 4, 2); and which were solvable (M,)."""
    m = len(img)
    X, Y = obj_xy[:, 0], obj_xy[:, 1]
    x, y = img[..., 0], img[..., 1]
    A = np.zeros((m, 8, 8))
    A[:, 0::2, 0], A[:, 0::2, 1], A[:, 0::2, 2] = X, Y, 1.0
    A[:, 0::2, 6], A[:, 0::2, 7] = -x * X, -x * Y
    A[:, 1::2, 3], A[:, 1::2, 4], A[:, 1::2, 5] = X, Y, 1.0
    A[:, 1::2, 6], A[:, 1::2, 7] = -y * X, -y * Y
    rhs = np.empty((m, 8))
    rhs[:, 0::2], rhs[:, 1::2] = x, y
    ok = np.abs(np.linalg.det(A)) > 1e-30
    A[~ok] = np.eye(8)
    h = np.linalg.solve(A, rhs[..., None])[..., 0]
    return np.concatenate([h, np.ones((m, 1))], axis=1).reshape(m, 3, 3), ok


def ippe_rotations(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two IPPE rotations (M, 3, 3) each, from homographies with H[2, 2] = 1."""
    p, q = H[:, 0, 2], H[:, 1, 2]  # the plane origin's image point
    j00 = H[:, 0, 0] - H[:, 2, 0] * p
    j01 = H[:, 0, 1] - H[:, 2, 1] * p
    j10 = H[:, 1, 0] - H[:, 2, 0] * q
    j11 = H[:, 1, 1] - H[:, 2, 1] * q
    # R_v turns the camera's z axis onto the ray through (p, q).
    s = np.sqrt(p * p + q * q + 1)
    t = np.sqrt(p * p + q * q)
    costh, sinth = 1 / s, np.sqrt(np.maximum(1 - 1 / (s * s), 0.0))
    safe = t > 1e-12
    k0 = np.where(safe, p / np.where(safe, t, 1), 0.0)
    k1 = np.where(safe, q / np.where(safe, t, 1), 0.0)
    Rv = np.empty((len(H), 3, 3))
    Rv[:, 0, 0] = (costh - 1) * k0 * k0 + 1
    Rv[:, 0, 1] = Rv[:, 1, 0] = k0 * k1 * (costh - 1)
    Rv[:, 0, 2], Rv[:, 1, 2] = k0 * sinth, k1 * sinth
    Rv[:, 1, 1] = (costh - 1) * k1 * k1 + 1
    Rv[:, 2, 0], Rv[:, 2, 1] = -k0 * sinth, -k1 * sinth
    Rv[:, 2, 2] = (costh - 1) * (k0 * k0 + k1 * k1) + 1
    b00 = Rv[:, 0, 0] - p * Rv[:, 2, 0]
    b01 = Rv[:, 0, 1] - p * Rv[:, 2, 1]
    b10 = Rv[:, 1, 0] - q * Rv[:, 2, 0]
    b11 = Rv[:, 1, 1] - q * Rv[:, 2, 1]
    det = b00 * b11 - b01 * b10
    i00, i01, i10, i11 = b11 / det, -b01 / det, -b10 / det, b00 / det
    a00 = i00 * j00 + i01 * j10
    a01 = i00 * j01 + i01 * j11
    a10 = i10 * j00 + i11 * j10
    a11 = i10 * j01 + i11 * j11
    ata00 = a00 * a00 + a01 * a01
    ata01 = a00 * a10 + a01 * a11
    ata11 = a10 * a10 + a11 * a11
    gamma = np.sqrt(0.5 * (ata00 + ata11 + np.sqrt((ata00 - ata11) ** 2 + 4 * ata01 * ata01)))
    r00, r01, r10, r11 = a00 / gamma, a01 / gamma, a10 / gamma, a11 / gamma
    c0 = np.sqrt(np.maximum(1 - r00 * r00 - r10 * r10, 0.0))
    c1 = np.sqrt(np.maximum(1 - r01 * r01 - r11 * r11, 0.0))
    c1 = np.where(-r00 * r01 - r10 * r11 < 0, -c1, c1)  # the two columns are orthogonal
    out = []
    for sign in (1.0, -1.0):
        col0 = np.stack([r00, r10, sign * c0], axis=1)
        col1 = np.stack([r01, r11, sign * c1], axis=1)
        M = np.stack([col0, col1, np.cross(col0, col1)], axis=2)
        out.append(Rv @ M)
    return out[0], out[1]


def translations(R: np.ndarray, obj_xy: np.ndarray, img: np.ndarray) -> np.ndarray:
    """Least-squares t (M, 3) given rotations, plane points (4, 2), normalised image (M, 4, 2)."""
    P = np.einsum("mij,kj->mki", R[:, :, :2], obj_xy)  # (M, 4, 3) rotated plane points
    u, v = img[..., 0], img[..., 1]
    m, k = u.shape
    A = np.zeros((m, 2 * k, 3))
    A[:, 0::2, 0], A[:, 0::2, 2] = 1.0, -u
    A[:, 1::2, 1], A[:, 1::2, 2] = 1.0, -v
    b = np.empty((m, 2 * k))
    b[:, 0::2] = u * P[..., 2] - P[..., 0]
    b[:, 1::2] = v * P[..., 2] - P[..., 1]
    AtA = np.einsum("mki,mkj->mij", A, A)
    Atb = np.einsum("mki,mk->mi", A, b)
    return np.linalg.solve(AtA, Atb[..., None])[..., 0]


def reprojection_rms(
    R: np.ndarray, t: np.ndarray, obj_xy: np.ndarray, img: np.ndarray
) -> np.ndarray:
    """RMS distance (M,) in normalised image units between projected and measured points."""
    P = np.einsum("mij,kj->mki", R[:, :, :2], obj_xy) + t[:, None, :]
    z = np.where(np.abs(P[..., 2]) > 1e-12, P[..., 2], 1e-12)
    d = P[..., :2] / z[..., None] - img
    return np.sqrt(np.mean(np.sum(d * d, axis=2), axis=1))
